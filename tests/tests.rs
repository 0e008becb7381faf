//! Integration tests of the `platoon` command, one module per area.

mod bench;
mod check;
mod common;
mod conditional;
mod cosim;
mod departures;
mod design;
mod distributed;
mod docs;
mod edge;
mod errors;
mod faults;
mod fit;
mod foxglove;
mod fuzz;
mod golden;
mod isolation;
mod lookahead;
mod markov;
mod ns3;
mod paper;
mod plexe_cosim;
mod predict;
mod simulate;
mod sweep;
mod tls;
