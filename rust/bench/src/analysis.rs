//! `platoon bench --only analysis` and `--only markov`.

use super::*;

/// Structured against dense on the same platoons, and the structured path alone on long ones.
/// The numpy dense verdict (`tools/numpy_dense_mss.py`) on the matrices of Lemma 1 of `pl`:
/// its seconds and radii; an error naming the script when it fails.
fn numpy_dense(pl: &Platoon) -> Result<(f64, f64, f64)> {
    let py = venv_python()?;
    let l = lemma1(pl);
    let m = |x: &DMatrix<f64>| {
        serde_json::json!({"rows": x.nrows(), "cols": x.ncols(),
            "data": (0..x.nrows()).flat_map(|r| (0..x.ncols()).map(move |c| x[(r, c)])).collect::<Vec<_>>()})
    };
    let doc = serde_json::json!({"a": m(&l.a), "cal_b": m(&l.cal_b), "c_v": m(&l.c_v),
        "p_theta_v": l.p_theta_v.as_slice()});
    let file =
        std::env::temp_dir().join(format!("platoon-bench-lemma1-{}.json", std::process::id()));
    std::fs::write(&file, doc.to_string())?;
    let root = crate::project_root();
    let name = "numpy dense verdict, tools/numpy_dense_mss.py";
    let v = baseline_json(
        name,
        std::process::Command::new(py)
            .arg(root.join("tools/numpy_dense_mss.py"))
            .arg(&file),
    );
    let _ = std::fs::remove_file(&file);
    let v = v?;
    Ok((
        figure(&v, &["seconds"], name)?,
        figure(&v, &["rho_mean"], name)?,
        figure(&v, &["rho_variance"], name)?,
    ))
}

pub(super) fn analysis(
    rows: &mut Vec<Row>,
    reps: usize,
    dense_max: usize,
    numpy_max: usize,
) -> Result<()> {
    // The numpy dense verdict, what a researcher would write, against the structured one.
    for n in 2..=numpy_max {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, n as u64);
        let an = analyze(&pl);
        let s = time(reps, || analyze(&pl));
        let (d, rm, rv) = numpy_dense(&pl)?;
        // The same numbers, or the comparison means nothing (repeated eigenvalues aside:
        // the synthetic vehicles all differ).
        let (sm, sv) = (
            an.rho_mean.unwrap_or(f64::NAN),
            an.rho_variance.unwrap_or(f64::NAN),
        );
        if (rm - sm).abs() > 1e-6 || (rv - sv).abs() > 1e-6 {
            anyhow::bail!("baseline numpy dense verdict computed other radii than the structured one at N = {n}: {rm:.9} / {rv:.9} against {sm:.9} / {sv:.9}, so its time compares nothing");
        }
        println!(
            "MSS verdict N = {n} ({} states): structured {:.3} ms, numpy dense {:.3} s",
            pl.vehicle(0).n_x() * n,
            s * 1e3,
            d
        );
        rows.push(Row::vs(
            "MSS verdict (Theorem 1) vs numpy dense eigvals",
            n,
            s,
            d,
        ));
    }
    // Structured vs dense on the same platoons.
    for n in 2..=dense_max {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, n as u64);
        let s = time(reps, || analyze(&pl));
        let d = time(1, || lemma1(&pl).radii());
        rows.push(Row::vs("MSS verdict (Theorem 1), common-shock", n, s, d));
    }
    for n in 2..=dense_max.min(4) {
        let pl = synthetic_platoon(n, Strategy::HoldMeasurement, 10 + n as u64);
        let an = analyze(&pl);
        let s = time(reps, || stationary(&pl, &an, 35.0));
        let d = time(1, || lemma1(&pl).stationary(35.0, false));
        rows.push(Row::vs(
            "stationary covariance (Corollary 1), hold-measurement",
            n,
            s,
            d,
        ));
    }
    for n in [5usize, 10, 30] {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, 20 + n as u64);
        let y0 = ramp(200, 35.0);
        let s = time(reps, || {
            predict(&pl, &y0, &|_| {}).expect("Bernoulli links")
        });
        let d = time(1, || lemma1(&pl).moments(&y0));
        rows.push(Row::vs("Lemma 2 recursion, 200 steps", n, s, d));
    }
    {
        // The dense recursion at the prediction target's platoon size, over fewer steps.
        let pl = synthetic_platoon(100, Strategy::HoldErrorAndControl, 100);
        let y0 = ramp(50, 35.0);
        let s = time(1, || predict(&pl, &y0, &|_| {}).expect("Bernoulli links"));
        let d = time(1, || lemma1(&pl).moments(&y0));
        rows.push(Row::vs("Lemma 2 recursion, 50 steps", 100, s, d));
    }
    // The structured path at the sizes the issue asks for.
    for n in [1000usize, 10_000] {
        let pl = synthetic_platoon(n, Strategy::HoldErrorAndControl, n as u64);
        rows.push(Row::alone(
            "MSS verdict (Theorem 1), common-shock",
            n,
            time(reps, || analyze(&pl)),
        ));
    }
    // O(N^2) pair blocks: 500 vehicles are 125,250 Stein solves and 25 M stored numbers.
    for n in [200usize, 500] {
        let pl = synthetic_platoon(n, Strategy::HoldMeasurement, n as u64);
        let an = analyze(&pl);
        rows.push(Row::alone(
            "stationary covariance (Corollary 1), hold-measurement",
            n,
            time(if n > 200 { 1 } else { reps }, || {
                stationary(&pl, &an, 35.0)
            }),
        ));
    }
    let pl = synthetic_platoon(100, Strategy::HoldErrorAndControl, 100);
    let y0 = ramp(1000, 35.0);
    rows.push(Row::alone(
        "Lemma 2 recursion, 1000 steps",
        100,
        time(1, || predict(&pl, &y0, &|_| {}).expect("Bernoulli links")),
    ));
    Ok(())
}

/// Bursty links: the structured MJLS results ([`platoon_mss::markov`]) against the dense
/// product-chain MJLS ([`platoon_mss::markov::dense`]) on the same platoons, and alone at the
/// issue's sizes.
pub(super) fn markov(rows: &mut Vec<Row>, reps: usize) {
    use platoon_mss::markov::dense::DenseMjls;
    // The verdict: per-vehicle radii against the eigenvalues of the product-chain operators.
    for (n, shared) in [(2usize, false), (2, true), (3, true)] {
        let pl = synthetic_markov(n, shared, n as u64);
        let links = pl.markov_links().expect("Markov links").clone();
        let s = time(reps, || analyze(&pl));
        let dense = DenseMjls::new(&pl, &links);
        let d = time(1, || (dense.rho_mean(), dense.rho_variance()));
        rows.push(Row::vs(
            format!(
                "Markov verdict, {} chain(s) vs product chain",
                if shared { "shared" } else { "per-link" }
            ),
            n,
            s,
            d,
        ));
    }
    let n = 1000;
    {
        let pl = synthetic_markov(n, false, n as u64);
        rows.push(Row::alone(
            "Markov verdict, per-link heterogeneous chains",
            n,
            time(reps, || analyze(&pl)),
        ));
    }
    // Lemma 2 against the product-chain recursion.
    let y0 = ramp(200, 35.0);
    for shared in [false, true] {
        for n in 2usize..=6 {
            let pl = synthetic_markov(n, shared, 10 + n as u64);
            let links = pl.markov_links().expect("Markov links").clone();
            let s = time(reps, || {
                predict(&pl, &y0, &|_| {}).expect("within the exact size")
            });
            let dense = DenseMjls::new(&pl, &links);
            let d = time(1, || dense.moments(&y0));
            rows.push(Row::vs(
                format!(
                    "Markov Lemma 2, 200 steps, {} vs product chain",
                    if shared { "shared" } else { "per-link" }
                ),
                n,
                s,
                d,
            ));
        }
    }
    let pl = synthetic_markov(8, false, 8);
    rows.push(Row::alone(
        "Markov Lemma 2, 200 steps, per-link chains",
        8,
        time(1, || {
            predict(&pl, &y0, &|_| {}).expect("within the exact size")
        }),
    ));
    let pl = synthetic_markov(100, true, 100);
    let y0 = ramp(1000, 35.0);
    rows.push(Row::alone(
        "Markov Lemma 2, 1000 steps, shared chain",
        100,
        time(1, || predict(&pl, &y0, &|_| {}).expect("shared: any size")),
    ));
}
