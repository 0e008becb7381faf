//! `platoon bench --only fit`: `platoon fit`'s models on a 10-link trace of 1,000,000 beacons
//! (100,000 per link, one run), drawn by the simulator's own Gilbert–Elliott sampler
//! (`p_good_to_bad` 0.02, `p_bad_to_good` 0.15, losses 0.03 and 0.75): the CSV parsed, the
//! Bernoulli and Gilbert fits (transition counts), the Gilbert–Elliott fit (EM with its six
//! restarts) and its intervals, per link as `platoon fit` runs them. The baseline, measured in
//! the same run, is one pass that counts the receptions of every sequence: what any fit costs
//! at least. Issue 34's targets: the Gilbert fit under 2 s, Gilbert–Elliott under 30 s.

use super::*;
use platoon_channel::markov::{MarkovChain, MarkovLinks};
use platoon_channel::{ChannelModel, ChannelSampler};

pub(super) fn fit(rows: &mut Vec<Row>, reps: usize) -> Result<()> {
    let (links, per_link) = (10usize, 100_000u64);
    let model = ChannelModel::Markov {
        links: MarkovLinks {
            chains: (0..links)
                .map(|_| MarkovChain::gilbert_elliott(0.02, 0.15).expect("a chain"))
                .collect(),
            shared: false,
            arrival: vec![vec![0.97, 0.25]; links],
        },
        gilbert_elliott: true,
    };
    let mut sampler = ChannelSampler::new(&model, 7, 0, 1);
    let mut theta = vec![0.0; links];
    let mut csv = String::with_capacity(16 * links * per_link as usize);
    csv.push_str("step,link,received\n");
    for k in 0..per_link {
        sampler.draw(k, None, &mut theta);
        for (i, t) in theta.iter().enumerate() {
            csv.push_str(&format!("{k},{},{}\n", i + 1, *t as u8));
        }
    }
    let time = |f: &mut dyn FnMut()| {
        let mut t: Vec<f64> = (0..reps.max(1))
            .map(|_| {
                let started = std::time::Instant::now();
                f();
                started.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let mut trace = None;
    let parse =
        time(&mut || trace = Some(platoon_fit::trace::parse(&csv, "bench").expect("a trace")));
    let trace = trace.expect("parsed");
    let seqs: Vec<Vec<&[bool]>> = trace.links().iter().map(|l| trace.of_link(*l)).collect();
    let mut sink = 0u64;
    let baseline = time(&mut || {
        for s in &seqs {
            sink += s
                .iter()
                .map(|x| x.iter().filter(|b| **b).count() as u64)
                .sum::<u64>();
        }
    });
    let gilbert = time(&mut || {
        for s in &seqs {
            let b = platoon_fit::bernoulli(s, 0.95).expect("a fit");
            let g = platoon_fit::gilbert(s, 0.95).expect("a fit");
            sink += (b.p.estimate + g.p_good_to_bad.estimate > 0.0) as u64;
        }
    });
    let mut fits = Vec::new();
    let ge = time(&mut || {
        fits = seqs
            .iter()
            .map(|s| platoon_fit::hidden(s, &platoon_fit::HiddenOptions::default()).expect("a fit"))
            .collect();
    });
    let intervals = time(&mut || {
        for (s, f) in seqs.iter().zip(&fits) {
            sink += platoon_fit::hidden::intervals(s, f, 0.95).is_some() as u64;
        }
    });
    std::hint::black_box(sink);
    let beacons = links as u64 * per_link;
    println!(
        "platoon fit's models, {links} links x {per_link} beacons ({beacons} beacons), median of {} rounds:",
        reps.max(1)
    );
    println!("  one counting pass over every sequence (baseline) {baseline:>9.3} s");
    println!("  parsing the CSV trace                            {parse:>9.3} s");
    println!("  Bernoulli and Gilbert fits (target < 2 s)        {gilbert:>9.3} s");
    println!("  Gilbert-Elliott by EM, 6 restarts (target < 30 s){ge:>9.3} s");
    println!("  its intervals (observed information)             {intervals:>9.3} s");
    for (what, t) in [
        ("Bernoulli and Gilbert", gilbert),
        ("Gilbert-Elliott EM", ge),
        ("Gilbert-Elliott intervals", intervals),
        ("parsing the CSV", parse),
    ] {
        rows.push(Row::vs(
            format!("fit, 10 links x 100,000 beacons: {what} vs one counting pass (s)"),
            beacons as usize,
            t,
            baseline,
        ));
    }
    Ok(())
}
