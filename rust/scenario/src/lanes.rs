//! Lane-level route validation: whether the platoon can drive its route when SUMO may not
//! change its lanes (`sumo.lane_changes = "off"`).
//!
//! Without lane changes a vehicle stays on the lane sequence that the network's connections
//! give: from lane `l` of edge `a` it enters edge `b` on a lane that a `<connection from="a"
//! to="b" fromLane="l">` leads to. Where a lane has several connections to the next edge, SUMO
//! takes the one whose continuation along the route is the longest (its "best lanes"), so the
//! route is drivable from `depart_lane` exactly when some chain of connections reaches the
//! last edge. When none does, SUMO stops the vehicle at the lane's end ("no connection to the
//! next edge"): that is bad input, said before the run with the edge pair, the lane and the
//! fix. The bridge runs the same check on networks inside the SUMO package
//! (`bridge/platoon_bridge/scene.py`, `lane_plan`).

use std::collections::{HashMap, HashSet};

/// The lanes of each normal edge (allowed for passenger cars, SUMO's default vehicle class)
/// and the lane-to-lane connections between normal edges.
#[derive(Debug, Default)]
pub struct LaneGraph {
    /// Edge → number of lanes.
    pub lanes: HashMap<String, u32>,
    /// Edge → its lanes that passenger cars may use.
    pub allowed: HashMap<String, HashSet<u32>>,
    /// (from edge, from lane, to edge) → the lanes of `to` it connects to.
    pub links: HashMap<(String, u32, String), Vec<u32>>,
}

/// Whether a lane with these `allow` / `disallow` attributes admits passenger cars.
fn admits_passenger(allow: Option<&str>, disallow: Option<&str>) -> bool {
    let has = |list: &str, what: &[&str]| list.split_whitespace().any(|t| what.contains(&t));
    match (allow, disallow) {
        (Some(a), _) => has(a, &["all", "passenger", "private"]),
        (None, Some(d)) => !has(d, &["all", "passenger", "private"]),
        (None, None) => true,
    }
}

impl LaneGraph {
    /// The graph of a parsed `.net.xml`.
    pub fn of(doc: &roxmltree::Document) -> Self {
        let mut g = LaneGraph::default();
        for node in doc.root_element().children().filter(|n| n.is_element()) {
            match node.tag_name().name() {
                "edge" if node.attribute("function") != Some("internal") => {
                    let Some(id) = node.attribute("id") else {
                        continue;
                    };
                    let mut n = 0;
                    let mut ok = HashSet::new();
                    for lane in node.children().filter(|c| c.has_tag_name("lane")) {
                        let index = lane
                            .attribute("index")
                            .and_then(|i| i.parse::<u32>().ok())
                            .unwrap_or(n);
                        n = n.max(index + 1);
                        if admits_passenger(lane.attribute("allow"), lane.attribute("disallow")) {
                            ok.insert(index);
                        }
                    }
                    g.lanes.insert(id.to_string(), n);
                    g.allowed.insert(id.to_string(), ok);
                }
                "connection" => {
                    let attr = |a: &str| node.attribute(a);
                    if let (Some(a), Some(b), Some(fl), Some(tl)) =
                        (attr("from"), attr("to"), attr("fromLane"), attr("toLane"))
                    {
                        if a.starts_with(':') || b.starts_with(':') {
                            continue; // inside a junction
                        }
                        if let (Ok(fl), Ok(tl)) = (fl.parse::<u32>(), tl.parse::<u32>()) {
                            g.links
                                .entry((a.to_string(), fl, b.to_string()))
                                .or_default()
                                .push(tl);
                        }
                    }
                }
                _ => {}
            }
        }
        g
    }

    /// The lanes of `edge` that cars may use, in order.
    fn usable(&self, edge: &str) -> Vec<u32> {
        let mut v: Vec<u32> = self
            .allowed
            .get(edge)
            .map(|s| s.iter().copied().collect())
            .unwrap_or_default();
        v.sort_unstable();
        v
    }

    /// For each edge of `route` and each of its lanes, how many further edges of the route a
    /// vehicle reaches from it without changing lanes (SUMO's best continuation).
    fn depth(&self, route: &[String]) -> Vec<HashMap<u32, usize>> {
        let n = route.len();
        let mut depth: Vec<HashMap<u32, usize>> = vec![HashMap::new(); n];
        for l in self.usable(&route[n - 1]) {
            depth[n - 1].insert(l, 0);
        }
        for j in (0..n.saturating_sub(1)).rev() {
            for l in self.usable(&route[j]) {
                let d = self
                    .links
                    .get(&(route[j].clone(), l, route[j + 1].clone()))
                    .into_iter()
                    .flatten()
                    .filter_map(|t| depth[j + 1].get(t).map(|d| d + 1))
                    .max()
                    .unwrap_or(0);
                depth[j].insert(l, d);
            }
        }
        depth
    }

    /// `Ok` when the route is drivable from `depart_lane` without lane changes; otherwise the
    /// field at fault and the message, with the lanes driven and the fix.
    pub fn check(&self, route: &[String], depart_lane: u32) -> Result<(), (&'static str, String)> {
        let first = &route[0];
        let lanes = self.lanes.get(first).copied().unwrap_or(0);
        if depart_lane >= lanes {
            return Err((
                "sumo.depart_lane",
                format!("edge \"{first}\" of the route has {lanes} lane(s) (0 to {}); got {depart_lane}", lanes.saturating_sub(1)),
            ));
        }
        if !self.usable(first).contains(&depart_lane) {
            return Err((
                "sumo.depart_lane",
                format!("lane {depart_lane} of edge \"{first}\" does not admit passenger cars"),
            ));
        }
        let depth = self.depth(route);
        let last = route.len() - 1;
        if depth[0].get(&depart_lane) == Some(&last) {
            return Ok(());
        }
        // The lanes SUMO drives, to the lane that ends.
        let (mut j, mut l) = (0, depart_lane);
        let mut driven = vec![format!("{}_{l}", route[0])];
        while j < last {
            let next = self
                .links
                .get(&(route[j].clone(), l, route[j + 1].clone()))
                .into_iter()
                .flatten()
                .filter_map(|t| depth[j + 1].get(t).map(|d| (*d, std::cmp::Reverse(*t))))
                .max();
            let Some((_, std::cmp::Reverse(t))) = next else {
                break;
            };
            (j, l) = (j + 1, t);
            driven.push(format!("{}_{l}", route[j]));
        }
        let good: Vec<String> = self
            .usable(first)
            .into_iter()
            .filter(|l| depth[0].get(l) == Some(&last))
            .map(|l| l.to_string())
            .collect();
        let fix = match good.as_slice() {
            [] => format!("no lane of edge \"{first}\" reaches the end of the route without lane changes: set sumo.lane_changes = \"strategic\", or shorten the route"),
            [one] => format!("choose depart_lane = {one}, or set sumo.lane_changes = \"strategic\""),
            many => format!("choose depart_lane = one of {}, or set sumo.lane_changes = \"strategic\"", many.join(", ")),
        };
        Err((
            "sumo.route",
            format!(
                "with lane_changes = \"off\" the platoon cannot drive this route: lane \"{}_{l}\" of edge \"{}\" has no connection to edge \"{}\" (the lanes from depart_lane = {depart_lane}: {}); {fix}",
                route[j],
                route[j],
                route[j + 1],
                driven.join(" -> "),
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn graph(xml: &str) -> LaneGraph {
        LaneGraph::of(&roxmltree::Document::parse(xml).unwrap())
    }

    /// a (2 lanes) → b (2 lanes) → c (1 lane); lane 1 of b ends: it has no connection to c.
    const NET: &str = r#"<net>
        <edge id=":j_0" function="internal"><lane id=":j_0_0" index="0"/></edge>
        <edge id="a"><lane id="a_0" index="0"/><lane id="a_1" index="1"/></edge>
        <edge id="b"><lane id="b_0" index="0"/><lane id="b_1" index="1"/></edge>
        <edge id="c"><lane id="c_0" index="0"/></edge>
        <connection from="a" to="b" fromLane="0" toLane="0" via=":j_0_0"/>
        <connection from="a" to="b" fromLane="1" toLane="1"/>
        <connection from="b" to="c" fromLane="0" toLane="0"/>
        <connection from=":j_0" to="b" fromLane="0" toLane="0"/>
    </net>"#;

    fn route(r: &[&str]) -> Vec<String> {
        r.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn a_lane_that_ends_on_the_route_is_named_with_the_fix() {
        let g = graph(NET);
        assert_eq!(g.check(&route(&["a", "b", "c"]), 0), Ok(()));
        let (field, msg) = g.check(&route(&["a", "b", "c"]), 1).unwrap_err();
        assert_eq!(field, "sumo.route");
        assert!(
            msg.contains("lane \"b_1\" of edge \"b\" has no connection to edge \"c\""),
            "{msg}"
        );
        assert!(msg.contains("a_1 -> b_1"), "{msg}");
        assert!(
            msg.contains("choose depart_lane = 0, or set sumo.lane_changes = \"strategic\""),
            "{msg}"
        );
        // Without the last edge the same lane is fine.
        assert_eq!(g.check(&route(&["a", "b"]), 1), Ok(()));
    }

    #[test]
    fn sumo_takes_the_connection_that_goes_furthest() {
        // Lane 0 of a connects to both lanes of b; only b_0 goes on to c.
        let g = graph(&NET.replace(
            r#"<connection from="a" to="b" fromLane="1" toLane="1"/>"#,
            r#"<connection from="a" to="b" fromLane="0" toLane="1"/>"#,
        ));
        assert_eq!(g.check(&route(&["a", "b", "c"]), 0), Ok(()));
        let (field, msg) = g.check(&route(&["a", "b", "c"]), 1).unwrap_err();
        assert_eq!(field, "sumo.route");
        assert!(
            msg.contains("lane \"a_1\" of edge \"a\" has no connection to edge \"b\""),
            "{msg}"
        );
    }

    #[test]
    fn depart_lanes_out_of_range_or_closed_to_cars_are_named() {
        let g = graph(NET);
        let (field, msg) = g.check(&route(&["a", "b"]), 2).unwrap_err();
        assert_eq!(field, "sumo.depart_lane");
        assert!(msg.contains("has 2 lane(s) (0 to 1); got 2"), "{msg}");
        let g = graph(&NET.replace(
            r#"<lane id="a_1" index="1"/>"#,
            r#"<lane id="a_1" index="1" allow="bus"/>"#,
        ));
        assert_eq!(
            g.check(&route(&["a", "b"]), 1).unwrap_err().0,
            "sumo.depart_lane"
        );
        // Lane 0 still drives.
        assert_eq!(g.check(&route(&["a", "b", "c"]), 0), Ok(()));
    }

    #[test]
    fn no_lane_that_reaches_the_end_says_to_allow_lane_changes() {
        let g = graph(&NET.replace(
            r#"<connection from="b" to="c" fromLane="0" toLane="0"/>"#,
            "",
        ));
        let (_, msg) = g.check(&route(&["a", "b", "c"]), 0).unwrap_err();
        assert!(
            msg.contains("no lane of edge \"a\" reaches the end of the route without lane changes"),
            "{msg}"
        );
    }
}
