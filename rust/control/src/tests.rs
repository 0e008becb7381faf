//! The runtime controller against the analysis model `F_i`: the same platoon, driven by the
//! same recorded channel outcomes, must give the same positions and tracking errors to
//! round-off.

use super::{BlockBank, ControllerBank, VehicleController};
use nalgebra::DVector;
use platoon_mss::Strategy;
use platoon_mss::VehicleBlocks;
use platoon_mss::VehicleModel;
use proptest::prelude::*;

fn blocks(g: f64, k: f64, c: f64, lambda: f64, h: f64, strategy: Strategy) -> VehicleBlocks {
    platoon_mss::vehicle::paper_family(g, k, c, lambda, h, strategy).unwrap()
}

/// Positions and tracking errors `[k][i]` from the `F_i` state-space form.
fn run_model(
    models: &[VehicleModel],
    y0: &[f64],
    theta: &[Vec<f64>],
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut x: Vec<DVector<f64>> = models.iter().map(|m| DVector::zeros(m.n_x())).collect();
    let (mut pos, mut zeta) = (Vec::new(), Vec::new());
    for k in 0..y0.len() {
        let y: Vec<f64> = x
            .iter()
            .zip(models)
            .map(|(x, m)| m.c_y.dot(&x.transpose()))
            .collect();
        let mut z = Vec::new();
        for i in 0..models.len() {
            let m = &models[i];
            let y_prev = if i == 0 { y0[k] } else { y[i - 1] };
            z.push(m.c_zeta.dot(&x[i].transpose()) + m.d_zeta * y_prev);
            let v = &m.c_v * &x[i] + &m.d_v * y_prev;
            x[i] = &m.a * &x[i] + &m.b * v * theta[k][i];
        }
        pos.push(y);
        zeta.push(z);
    }
    (pos, zeta)
}

/// The same with the runtime controllers and the plants as separate blocks.
fn run_runtime(
    blocks: &[VehicleBlocks],
    y0: &[f64],
    theta: &[Vec<f64>],
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut ctrl: Vec<VehicleController> = blocks.iter().map(VehicleController::new).collect();
    let mut plant: Vec<BlockBank> = blocks.iter().map(|b| BlockBank::new(&b.plant, 1)).collect();
    let mut y_last = vec![0.0; blocks.len()];
    let (mut pos, mut zeta) = (Vec::new(), Vec::new());
    for k in 0..y0.len() {
        let y: Vec<f64> = plant
            .iter()
            .map(|p| {
                let mut out = [0.0];
                p.state_output(&mut out);
                out[0]
            })
            .collect();
        let mut z = Vec::new();
        for i in 0..blocks.len() {
            let h = blocks[i].h;
            let y_prev = if i == 0 { y0[k] } else { y[i - 1] };
            z.push(y_prev - (1.0 + h) * y[i] + h * y_last[i]);
            let received = (theta[k][i] == 1.0).then_some(y_prev);
            let cmd = ctrl[i].step(received, y[i]);
            plant[i].advance(&[cmd]);
        }
        y_last.clone_from(&y);
        pos.push(y);
        zeta.push(z);
    }
    (pos, zeta)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn runtime_controller_reproduces_f_i(
        strategies in prop::collection::vec(prop::sample::select(Strategy::ALL.to_vec()), 1..5),
        params in prop::collection::vec((0.9f64..1.1, 1.2f64..1.45, -0.9f64..-0.84, 0.74f64..0.84, 3.0f64..5.0), 5),
        bits in prop::collection::vec(prop::bool::weighted(0.8), 5 * 120),
        speed in 5.0f64..40.0,
    ) {
        let n = strategies.len();
        let bl: Vec<VehicleBlocks> = strategies
            .iter()
            .zip(&params)
            .map(|(s, (g, k, c, l, h))| blocks(*g, *k, *c, *l, *h, *s))
            .collect();
        let models: Vec<VehicleModel> = bl.iter().map(VehicleModel::from_blocks).collect();
        let steps = 120;
        let y0: Vec<f64> = (0..steps).map(|k| speed * k as f64).collect();
        let theta: Vec<Vec<f64>> = (0..steps)
            .map(|k| (0..n).map(|i| if bits[k * 5 + i] { 1.0 } else { 0.0 }).collect())
            .collect();
        let (pa, za) = run_model(&models, &y0, &theta);
        let (pb, zb) = run_runtime(&bl, &y0, &theta);
        // Round-off: both sides do the same arithmetic in a different order on positions
        // up to |y| ~ 5e3 m; 1e-9 of the largest magnitude allows for the growth of
        // diverging (lossy) runs too.
        let scale = pa.iter().flatten().chain(za.iter().flatten()).fold(1.0f64, |m, v| m.max(v.abs()));
        for k in 0..steps {
            for i in 0..n {
                prop_assert!((pa[k][i] - pb[k][i]).abs() <= 1e-9 * scale, "position k={k} i={i}: {} vs {}", pa[k][i], pb[k][i]);
                prop_assert!((za[k][i] - zb[k][i]).abs() <= 1e-9 * scale, "zeta k={k} i={i}: {} vs {}", za[k][i], zb[k][i]);
            }
        }
    }
}

/// Lanes are independent: a bank of lanes equals the same number of single controllers, to
/// the bit. 19 lanes are two chunks of `W` = 8 and three lanes one by one.
#[test]
fn lanes_are_independent_runs() {
    for strategy in [
        Strategy::ExtrapolateMeasurement,
        Strategy::ZeroError,
        Strategy::HoldErrorAndControl,
        Strategy::ZeroMeasurement,
        Strategy::HoldMeasurement,
    ] {
        let b = blocks(1.0, 1.35, -0.88, 0.79, 4.0, strategy);
        let lanes = 2 * super::W + 3;
        let mut bank = ControllerBank::new(&b, lanes);
        let mut singles: Vec<VehicleController> =
            (0..lanes).map(|_| VehicleController::new(&b)).collect();
        for k in 0..50 {
            let theta: Vec<f64> = (0..lanes)
                .map(|l| ((k + l) % 3 != 0) as u8 as f64)
                .collect();
            let y_rx: Vec<f64> = (0..lanes).map(|l| (k * 3 + l) as f64).collect();
            let y_own: Vec<f64> = (0..lanes).map(|l| (k * 2 + l) as f64 * 0.9).collect();
            let mut cmd = vec![0.0; lanes];
            bank.step(&theta, &y_rx, &y_own, &mut cmd);
            for l in 0..lanes {
                let c = singles[l].step((theta[l] == 1.0).then_some(y_rx[l]), y_own[l]);
                assert_eq!(c.to_bits(), cmd[l].to_bits(), "{strategy:?} k={k} lane {l}");
            }
        }
    }
}
