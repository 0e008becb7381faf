//! Command-line arguments.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "platoon",
    version,
    about = "Mean-square stability of vehicle platoons over lossy V2V channels",
    long_about = "Analyse, predict and simulate predecessor-following platoons with \
                  constant time headway over lossy (Bernoulli, possibly spatially correlated) \
                  channels, after Gordon, Vargas and Peters."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the MSS verdict and the numbers behind it (Theorems 1 and 2, Corollary 1).
    Analyze {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Print one JSON object instead of the text report.
        #[arg(long)]
        json: bool,
        /// List every vehicle in the text report, even for long platoons.
        #[arg(long)]
        all: bool,
        /// Which stationary variances to compute: "all", "none" or "first K". They need every
        /// pair of vehicles, O(N²); by default as many as 5 s allow, the rest reported as not
        /// computed with the time they would take. The verdict is always given first.
        #[arg(long, value_name = "all|none|first K")]
        stationary: Option<String>,
    },
    /// Write the predicted mean and variance of every tracking error over time (Lemma 2).
    Predict {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output folder; `prediction.csv` and `prediction.json` are written there.
        #[arg(long)]
        out: PathBuf,
    },
    /// Monte-Carlo runs of the linear model beside the prediction, with a report.
    Simulate {
        #[command(flatten)]
        run: RunArgs,
    },
    /// Co-simulate in SUMO: the Python bridge over Zenoh, one SUMO run per realisation,
    /// recorded to MCAP, with the same report as `simulate` (and cosim.mcap).
    Cosim {
        #[command(flatten)]
        run: RunArgs,
        /// Bridge processes driven concurrently (default: the number of cores). The results do
        /// not depend on it.
        #[arg(long)]
        workers: Option<usize>,
        /// Runs that one SUMO steps together, each on its own copy of the network, in one
        /// message per step and direction (default: about 1,000 vehicles per SUMO, in even
        /// batches; 1 runs every run alone on the scene's own net). With background traffic
        /// the runs' traffic depends on it (docs/cosim.md, "Batched ensembles").
        #[arg(long, value_name = "B")]
        batch: Option<usize>,
        /// Show SUMO's window (sumo-gui).
        #[arg(long)]
        gui: bool,
        /// A Zenoh configuration file (JSON5), e.g. to go through a router.
        #[arg(long)]
        zenoh_config: Option<PathBuf>,
        /// The Python with the bridge installed (default: .venv/bin/python of the project).
        #[arg(long)]
        python: Option<PathBuf>,
        /// Take the runs from workers started by hand
        /// (`python -m platoon_bridge --connect tcp/HOST:7447 --worker`), for example on other
        /// machines through a router (see --zenoh-config), instead of spawning --workers
        /// local ones.
        #[arg(long)]
        external_workers: bool,
        /// The pool the external workers serve.
        #[arg(long, default_value = "default", requires = "external_workers")]
        pool: String,
        /// Longest wait for one step's state from SUMO [s]; a run that waits longer fails,
        /// named with its step. Raise it on a machine that runs many co-simulations at once.
        #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
        step_timeout: f64,
        /// Serve the kept runs (--keep-trajectories M) as they are computed over the Foxglove
        /// WebSocket protocol, on ADDR (default 127.0.0.1:8765; port 0 picks a free one, which
        /// is printed). Open it in Foxglove with "Open connection". The recording is the same
        /// with or without it.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        live: Option<String>,
        /// With --live: wait up to this long for a viewer to subscribe before the first run.
        #[arg(long, default_value_t = 0.0, value_name = "SECONDS", requires = "live")]
        live_wait: f64,
    },
    /// Check scenarios against their [expect] tables: the analysis verdict, and with --runs the
    /// conclusion of the calibrated test on simulated (or, with --cosim, co-simulated) runs. One
    /// line per check; exit code 0 when every expectation holds, 3 when one does not, 2 for bad
    /// input.
    Check {
        /// Scenario files (TOML), each with an [expect] table.
        #[arg(required = true)]
        scenarios: Vec<PathBuf>,
        /// Also run R realisations of every file and check its `conclusion` (at least 12 for a
        /// platoon of 10 over 200 steps, or the conclusion is "inconclusive": see `simulate`).
        #[arg(long, value_name = "R")]
        runs: Option<usize>,
        /// Co-simulate the runs in SUMO instead of simulating the linear model.
        #[arg(long, requires = "runs")]
        cosim: bool,
        /// Seed of the channel draws and of SUMO (default: each scenario's `channels.seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Family-wise false-rejection rate of the calibrated test.
        #[arg(long, default_value_t = 0.05)]
        alpha: f64,
        /// Write a JUnit XML report here: one testsuite per file, one testcase per check.
        #[arg(long, value_name = "FILE")]
        junit: Option<PathBuf>,
        /// Output folder: one folder per file with the files of `simulate` or `cosim`.
        #[arg(long, default_value = "out/check")]
        out: PathBuf,
        /// Worker bridges for --cosim (default: the number of cores).
        #[arg(long, requires = "cosim")]
        workers: Option<usize>,
        /// Runs one SUMO steps together for --cosim (default: about 1,000 vehicles per SUMO).
        #[arg(long, value_name = "B", requires = "cosim")]
        batch: Option<usize>,
    },
    /// Fit loss models to a loss trace (CSV: `link`, `received`, `step` or `time`, and
    /// optionally `run`): Bernoulli, Gilbert and a hidden chain (Gilbert–Elliott for 2
    /// states) per link, compared by log-likelihood and BIC. With --out, `fit.json` and, for
    /// two states, `fit.toml`: the `[channels]` table of the fitted Gilbert–Elliott chain.
    Fit {
        /// The loss trace (CSV with a header line).
        trace: PathBuf,
        /// Fit one model to every link together instead of one per link.
        #[arg(long)]
        pooled: bool,
        /// States of the hidden chain (2: Gilbert–Elliott).
        #[arg(long, default_value_t = 2)]
        states: usize,
        /// Confidence level of the intervals.
        #[arg(long, default_value_t = 0.95)]
        confidence: f64,
        /// Output folder for `fit.json` and `fit.toml`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Design from the conditions: search the controller's numbers and the compensation
    /// strategy for an objective of the exact analysis (the loss tolerance, the margins, the
    /// peak variance, the string-stability norms) under constraints, and the Pareto front of
    /// two; write the best designs as scenario files, each analysed again from its file
    /// (docs/design.md).
    Design {
        /// The scenario file (TOML); its optional [design] table says what is free.
        scenario: PathBuf,
        /// Output folder: best.toml, front-NN.toml, design.csv, front.csv, design.json and
        /// report.html.
        #[arg(long)]
        out: PathBuf,
        /// The objective (default: [design] objective, else loss-tolerance where the channel
        /// defines it, else variance-margin).
        #[arg(long, value_parser = platoon_scenario::OBJECTIVES)]
        objective: Option<String>,
        /// The two objectives of the Pareto front, A,B (default: [design] front, else the
        /// objective and peak-variance).
        #[arg(long, value_delimiter = ',', num_args = 2, value_parser = platoon_scenario::OBJECTIVES)]
        front: Vec<String>,
        /// Constraints besides mean-square stability, comma-separated (default: [design]
        /// constraints, else none).
        #[arg(long, value_delimiter = ',', value_parser = platoon_scenario::CONSTRAINTS)]
        constraints: Option<Vec<String>>,
        /// The seed of the random starts (default: [design] seed, else the file's).
        #[arg(long)]
        seed: Option<u64>,
        /// The budget of evaluations (default: [design] evaluations, else 3,000).
        #[arg(long)]
        evaluations: Option<usize>,
        /// Starts per strategy: the file's design and STARTS - 1 random points (default:
        /// [design] starts, else 3).
        #[arg(long)]
        starts: Option<usize>,
    },
    /// A Zenoh router, for co-simulation ensembles spread over machines: coordinator and
    /// workers connect to it. Runs until stopped (Ctrl-C).
    Router {
        /// Where to listen, e.g. tcp/0.0.0.0:7447 (repeat for several). Port 0 picks a free
        /// port; the endpoints really listened on are printed.
        #[arg(long, required = true)]
        listen: Vec<String>,
        /// A Zenoh configuration file (JSON5) for the rest: TLS certificates (listen on a
        /// tls/ endpoint then), user/password authentication, access control.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// The MSS verdict over a grid of scenario parameters: heat maps of the spectral radii and
    /// the MSS region, with CSV and JSON.
    Sweep {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// An axis, PATH=LO:HI:N: N values from LO to HI for the field at PATH, e.g.
        /// vehicles.1.p=0.5:1.0:51 (numbers in the path count [[vehicles]] tables from 1).
        /// Repeat for a grid.
        #[arg(long = "set", value_name = "PATH=LO:HI:N", required = true)]
        set: Vec<String>,
        /// Output folder: sweep.csv, sweep.json, the SVG figures and report.html.
        #[arg(long)]
        out: PathBuf,
        /// Also run R realisations at every grid point (Monte Carlo, or with --cosim in SUMO),
        /// each in points/<index>/, and add their coverage and conclusion to the sweep.
        #[arg(long, value_name = "R")]
        runs: Option<usize>,
        /// Co-simulate the runs of every grid point in SUMO (the scenario needs [sumo]).
        #[arg(long, requires = "runs")]
        cosim: bool,
        /// Worker bridges for --cosim (default: the number of cores).
        #[arg(long, requires = "cosim")]
        workers: Option<usize>,
        /// Runs one SUMO steps together for --cosim (default: about 1,000 vehicles per SUMO).
        #[arg(long, value_name = "B", requires = "cosim")]
        batch: Option<usize>,
        /// A Zenoh configuration file (JSON5) for --cosim.
        #[arg(long, requires = "cosim")]
        zenoh_config: Option<PathBuf>,
        /// Record grid points whose scenario is not valid (say, a loss rate that the chain at
        /// that point cannot give) as "invalid", with the reason, instead of ending the sweep.
        #[arg(long)]
        skip_invalid: bool,
    },
    /// Rebuild report.html from the files in a simulate (or co-simulation) output folder; for
    /// a co-simulation, also every file from its recording cosim.mcap alone.
    Report {
        /// The output folder of `simulate` or `cosim`.
        dir: PathBuf,
        /// Rebuild stats.csv, summary.json, analysis.json, departures.json and report.html
        /// from DIR/cosim.mcap (the default when only the recording is there).
        #[arg(long)]
        from_recording: bool,
        /// With --from-recording: the family-wise level of the calibrated test (the recording
        /// does not hold the --alpha it was run with).
        #[arg(long, default_value_t = 0.05)]
        alpha: f64,
    },
    /// Measure the speed figures, each beside a baseline run in the same process.
    Bench {
        /// Output folder for `bench.json`.
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
        /// Largest platoon for the dense Kronecker baseline (its cost grows as (N n)^6).
        #[arg(long, default_value_t = 4)]
        dense_max: usize,
        /// Largest platoon for the numpy dense baseline (numpy.linalg.eigvals on the
        /// (N n)^2 operator; about 22 s at N = 10).
        #[arg(long, default_value_t = 10)]
        numpy_max: usize,
        /// One repetition per figure instead of the median of three.
        #[arg(long)]
        quick: bool,
        /// Only these parts (repeat or comma-separate): monte-carlo, cosim, ensemble, analysis,
        /// markov, conditional (the leader-conditional prediction of 300 recorded leaders against
        /// the dense Lemma 2 per run), string (the string-stability norms against a frequency
        /// grid, and at N = 10,000 distinct loops), long (analyze at N = 10,000 and 100,000 and
        /// predict over 10^7 steps, with their peak memory), ns3 (the straight-road ensemble of
        /// 60 runs with ns-3's losses against drawn ones, and ns-3's start per worker), fit
        /// (`platoon fit`'s models on 10 links x 100,000 beacons), design (`platoon design` on the
        /// paper's section 5.2 file beside a random search of as many evaluations, and on the
        /// bursty example).
        #[arg(long, value_delimiter = ',', value_parser = ["monte-carlo", "cosim", "ensemble", "analysis", "markov", "conditional", "string", "long", "lookahead", "ns3", "fit", "design"])]
        only: Vec<String>,
        /// The Monte-Carlo part's scenario (default: the paper's homogeneous p = 0.9 example over
        /// 400 steps); its numpy baseline reads the same file.
        #[arg(long, value_name = "FILE")]
        scenario: Option<PathBuf>,
        /// Compare every ratio with a reference bench.json (for example the committed
        /// docs/bench/reference.json): print those that fell by more than 25%, and fail if one did.
        #[arg(long, value_name = "FILE")]
        compare: Option<PathBuf>,
    },
}

/// What `simulate` and `cosim` share.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The scenario file (TOML); `cosim` needs a [sumo] table.
    pub scenario: PathBuf,
    /// Number of independent realisations. The calibrated test needs enough runs for the
    /// number of points it tests: 12 for the paper's 10 followers over 200 steps, 14 over 800
    /// (the bootstrap over R runs cannot reach the critical value of a max over more points:
    /// docs/monte-carlo.md, "Very few runs"); with fewer, the conclusion is "inconclusive: too few runs to
    /// test", and summary.json's `min_runs` gives the number.
    #[arg(long)]
    pub runs: usize,
    /// Seed of the channel draws, and of SUMO (default: the scenario's `channels.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write the trajectories of the first M runs to trajectories.csv.
    #[arg(long, default_value_t = 0, value_name = "M")]
    pub keep_trajectories: usize,
    /// Family-wise false-rejection rate of the calibrated test of the prediction: the chance
    /// that a correct prediction is called "rejected", over all steps and vehicles at once.
    #[arg(long, default_value_t = 0.05)]
    pub alpha: f64,
    /// Output folder: stats.csv, summary.json, analysis.json, trajectories.csv, report.html.
    #[arg(long)]
    pub out: PathBuf,
}
