//! The transport room: the Zenoh session, the bridge processes, the pool's workers and the
//! lockstep of one run ([`run_on`]): declarations, waits under timeouts, decoding. The step
//! itself (state in, command out) is [`crate::step::Stepper`]; the scheduling of runs over
//! workers is [`crate::pool`].

use crate::{CosimError, CosimOptions, Cosimulated, RunResult, Timing};
use platoon_wire::{keys, State};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};
use zenoh::sample::SampleKind;
use zenoh::Wait;

pub(crate) fn z<T>(r: zenoh::Result<T>) -> Result<T, CosimError> {
    r.map_err(|e| CosimError::Zenoh(e.to_string()))
}

/// Opens the controller's Zenoh session and returns it with the endpoint the bridge should
/// connect to (empty when the session listens on no tcp endpoint).
pub fn open_session(opts: &CosimOptions) -> Result<(zenoh::Session, String), CosimError> {
    let config = match &opts.zenoh_config {
        Some(path) => z(zenoh::Config::from_file(path))?,
        None => {
            let mut c = zenoh::Config::default();
            z(c.insert_json5("mode", r#""peer""#))?;
            z(c.insert_json5("scouting/multicast/enabled", "false"))?;
            z(c.insert_json5("listen/endpoints", r#"["tcp/127.0.0.1:0"]"#))?;
            z(c.insert_json5("transport/link/tx/lease", "1000"))?;
            if opts.low_latency {
                // One small message per direction per step: Zenoh's low-latency transport (no
                // batching task, no QoS lanes); the bridge is told to match (`--low-latency`).
                z(c.insert_json5("transport/unicast/lowlatency", "true"))?;
                z(c.insert_json5("transport/unicast/qos/enabled", "false"))?;
            }
            c
        }
    };
    let session = z(zenoh::open(config).wait())?;
    let endpoint = session
        .info()
        .locators()
        .wait()
        .into_iter()
        .find(|l| l.protocol().as_str() == "tcp")
        .map(|l| l.to_string())
        // None is fine for external workers, which reach the session their own way.
        .unwrap_or_default();
    Ok((session, endpoint))
}

/// Opens a Zenoh session in router mode listening on `listen` (multicast scouting off), on
/// top of `config` (JSON5, e.g. TLS certificates, user/password authentication or access
/// control), and returns it with the endpoints it really listens on (port 0 resolved).
pub fn open_router(
    listen: &[String],
    config: Option<&Path>,
) -> Result<(zenoh::Session, Vec<String>), CosimError> {
    let mut c = match config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| CosimError::Setup(format!("--config {}: {e}", path.display())))?,
        None => zenoh::Config::default(),
    };
    z(c.insert_json5("mode", r#""router""#))?;
    z(c.insert_json5("scouting/multicast/enabled", "false"))?;
    let endpoints = serde_json::to_string(listen).expect("JSON");
    c.insert_json5("listen/endpoints", &endpoints)
        .map_err(|e| CosimError::Setup(format!("--listen {}: {e}", listen.join(" "))))?;
    let session = zenoh::open(c)
        .wait()
        .map_err(|e| CosimError::Setup(format!("cannot listen on {}: {e}", listen.join(", "))))?;
    let locators = session
        .info()
        .locators()
        .wait()
        .into_iter()
        .map(|l| l.to_string())
        .collect();
    Ok((session, locators))
}

/// A bridge process. Its standard error is read as it comes (so a chatty bridge never blocks
/// on a full pipe), and the last part of it is kept for error messages. Dropping it kills the
/// process if it is still there, however the run ended.
pub struct BridgeProcess {
    child: Child,
    stderr: std::sync::Arc<std::sync::Mutex<String>>,
}

impl BridgeProcess {
    /// Starts `python -m platoon_bridge --connect ENDPOINT <who...>`.
    pub fn spawn(endpoint: &str, who: &[&str], opts: &CosimOptions) -> Result<Self, CosimError> {
        if endpoint.is_empty() {
            return Err(CosimError::Setup(
                "the Zenoh session has no tcp listener to give the bridge: with --zenoh-config, listen on a tcp endpoint, or use --external-workers".into(),
            ));
        }
        let mut args = vec![
            "-m".to_string(),
            "platoon_bridge".into(),
            "--connect".into(),
            endpoint.to_string(),
            "--timeout".into(),
            format!("{}", opts.step_timeout.as_secs_f64().max(1.0) * 2.0),
        ];
        args.extend(who.iter().map(|w| w.to_string()));
        if opts.gui {
            args.push("--gui".into());
        }
        if opts.zenoh_config.is_none() && opts.low_latency {
            args.push("--low-latency".into());
        }
        let mut child = std::process::Command::new(&opts.python)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                CosimError::Setup(format!(
                    "cannot start the bridge with {}: {e}",
                    opts.python.display()
                ))
            })?;
        let stderr = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        if let Some(pipe) = child.stderr.take() {
            let keep = stderr.clone();
            std::thread::spawn(move || {
                use std::io::BufRead;
                for line in std::io::BufReader::new(pipe).lines().map_while(Result::ok) {
                    let mut k = keep.lock().expect("lock");
                    k.push_str(&line);
                    k.push('\n');
                    if k.len() > 16_384 {
                        let cut = k.len() - 8_192;
                        let cut = (cut..k.len())
                            .find(|&i| k.is_char_boundary(i))
                            .unwrap_or(cut);
                        k.drain(..cut);
                    }
                }
            });
        }
        Ok(Self { child, stderr })
    }

    /// The exit status, once the process has exited.
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// What the bridge wrote to standard error, after it exited (a short wait for the reader).
    pub fn stderr_text(&self) -> String {
        std::thread::sleep(Duration::from_millis(50));
        self.stderr.lock().expect("lock").trim().to_string()
    }
}

impl Drop for BridgeProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// What a worker's `next` query is answered with.
#[derive(Debug, Clone, PartialEq)]
enum Next {
    /// No run ready yet: the query is held until one is (or until a newer query replaces it,
    /// when the worker's own timeout has passed), so that the worker starts the run at once.
    Wait,
    Run(String),
    /// No more runs: an empty reply.
    Done,
}

/// The worker's `next` state, and its query held while no run is ready.
struct Handoff {
    next: Next,
    pending: Option<zenoh::query::Query>,
}

impl Handoff {
    /// Answers `q` from the current state, or holds it while there is nothing to say.
    fn answer(&mut self, q: zenoh::query::Query) {
        let reply = match &self.next {
            Next::Wait => {
                self.pending = Some(q); // an older one is dropped: the worker has asked again
                return;
            }
            Next::Run(run_id) => run_id.clone(),
            Next::Done => String::new(),
        };
        if q.reply(q.key_expr().clone(), reply).wait().is_ok() && self.next != Next::Done {
            self.next = Next::Wait;
        }
    }

    /// A new state; a held query is answered with it at once.
    fn set(&mut self, next: Next) {
        self.next = next;
        if let Some(q) = self.pending.take() {
            self.answer(q);
        }
    }
}

/// The coordinator's end of one worker bridge of a pool (`python -m platoon_bridge --worker`),
/// which serves run after run: it answers the worker's `next` queries with run ids, and
/// watches the worker's liveliness token. Local workers (spawned by `platoon cosim`) and
/// external ones (started by hand on other machines, through a router) are handled alike.
pub struct WorkerHandle {
    pub id: String,
    pool: String,
    next: std::sync::Arc<std::sync::Mutex<Handoff>>,
    _queryable: zenoh::query::Queryable<()>,
    alive: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    gone: bool,
}

impl WorkerHandle {
    /// The coordinator's end for worker `id` of `pool`.
    pub fn new(session: &zenoh::Session, pool: &str, id: &str) -> Result<Self, CosimError> {
        let next = std::sync::Arc::new(std::sync::Mutex::new(Handoff {
            next: Next::Wait,
            pending: None,
        }));
        let answer = next.clone();
        let queryable = z(session
            .declare_queryable(keys::pool_next(pool, id))
            .callback(move |q| answer.lock().expect("lock").answer(q))
            .wait())?;
        let alive = z(session
            .liveliness()
            .declare_subscriber(keys::pool_worker(pool, id))
            .history(true)
            .wait())?;
        Ok(Self {
            id: id.to_string(),
            pool: pool.to_string(),
            next,
            _queryable: queryable,
            alive,
            gone: false,
        })
    }

    /// Whether the worker's liveliness token has gone.
    pub fn is_gone(&mut self) -> bool {
        while let Ok(Some(tok)) = self.alive.try_recv() {
            self.gone = tok.kind() == SampleKind::Delete;
        }
        self.gone
    }

    /// Tells the worker there are no more runs (a local worker exits on that).
    pub fn finish(&self) {
        self.next.lock().expect("lock").set(Next::Done);
    }

    pub fn pool(&self) -> &str {
        &self.pool
    }
}

/// Declares the coordinator's liveliness token of `pool`: the workers it spawned exit when it
/// goes (the coordinator exiting, or killed).
pub fn declare_coordinator(
    session: &zenoh::Session,
    pool: &str,
) -> Result<zenoh::liveliness::LivelinessToken, CosimError> {
    z(session
        .liveliness()
        .declare_token(keys::pool_coordinator(pool))
        .wait())
}

/// Watches a pool for workers: each one that declares its liveliness token
/// (`platoon/pool/<pool>/workers/<id>`) is returned once by [`PoolWatch::arrived`].
pub struct PoolWatch {
    sub: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    seen: std::collections::BTreeSet<String>,
    prefix: String,
}

impl PoolWatch {
    pub fn new(session: &zenoh::Session, pool: &str) -> Result<Self, CosimError> {
        let sub = z(session
            .liveliness()
            .declare_subscriber(keys::pool_workers(pool))
            .history(true)
            .wait())?;
        Ok(Self {
            sub,
            seen: Default::default(),
            prefix: keys::pool_worker(pool, ""),
        })
    }

    /// Workers that appeared since the last call, waiting up to `wait` for the first one.
    pub fn arrived(&mut self, wait: Duration) -> Vec<String> {
        let mut new = Vec::new();
        let mut first = self.sub.recv_timeout(wait).ok().flatten();
        while let Some(tok) = first.take().or_else(|| self.sub.try_recv().ok().flatten()) {
            if tok.kind() == SampleKind::Put {
                if let Some(id) = tok.key_expr().as_str().strip_prefix(&self.prefix) {
                    if self.seen.insert(id.to_string()) {
                        new.push(id.to_string());
                    }
                }
            }
        }
        new
    }
}

type Fifo = zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>;

/// The next state message of a run or batch, waiting up to `timeout`; the reason when none
/// comes (the bridge's or the worker's liveliness token gone, or the time up).
fn next_state(
    states: &zenoh::pubsub::Subscriber<Fifo>,
    bridge_alive: &zenoh::pubsub::Subscriber<Fifo>,
    worker: &mut WorkerHandle,
    timeout: Duration,
) -> Result<zenoh::sample::Sample, String> {
    let deadline = Instant::now() + timeout;
    loop {
        // A state already here comes first: the bridge publishes its last state and then
        // drops its token, and the two arrive on different queues.
        if let Ok(Some(sample)) = states.try_recv() {
            return Ok(sample);
        }
        // The bridge's token: gone means the bridge died (after a last look for a state
        // that may still be in flight).
        let mut gone = false;
        while let Ok(Some(tok)) = bridge_alive.try_recv() {
            gone |= tok.kind() == SampleKind::Delete;
        }
        // The worker's own token too (it goes before a run's token is declared if the
        // worker dies while starting the run).
        gone |= worker.is_gone();
        if gone {
            if let Ok(Some(sample)) = states.recv_timeout(Duration::from_millis(200)) {
                return Ok(sample);
            }
            return Err("the bridge is gone (its liveliness token was dropped)".into());
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(format!(
                "no state from the bridge within {:.1} s",
                timeout.as_secs_f64()
            ));
        }
        match states.recv_timeout(left.min(Duration::from_millis(100))) {
            Ok(Some(sample)) => return Ok(sample),
            Ok(None) => continue,
            Err(e) => return Err(format!("state subscriber closed: {e}")),
        }
    }
}

/// The run's geometry message, if it has come (it is sent once, before state 0).
fn received_geometry(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
) -> Option<platoon_wire::Geometry> {
    let g = sub.try_recv().ok().flatten()?;
    serde_json::from_slice(&g.payload().to_bytes()).ok()
}

/// What the controller declares for a run, or a batch, under its id.
struct Declared {
    /// Answers the bridge's scene query.
    queryable: zenoh::query::Queryable<()>,
    states: zenoh::pubsub::Subscriber<Fifo>,
    timings: zenoh::pubsub::Subscriber<Fifo>,
    geometry: zenoh::pubsub::Subscriber<Fifo>,
    bridge_alive: zenoh::pubsub::Subscriber<Fifo>,
    commands: zenoh::pubsub::Publisher<'static>,
    token: zenoh::liveliness::LivelinessToken,
}

fn declare(
    session: &zenoh::Session,
    id: &str,
    scene: &platoon_wire::SceneMessage,
) -> Result<Declared, CosimError> {
    let scene = serde_json::to_vec(scene).expect("JSON");
    Ok(Declared {
        queryable: z(session
            .declare_queryable(keys::scene(id))
            .callback(move |q| {
                let _ = q.reply(q.key_expr().clone(), scene.clone()).wait();
            })
            .wait())?,
        states: z(session.declare_subscriber(keys::state(id)).wait())?,
        timings: z(session.declare_subscriber(keys::timing(id)).wait())?,
        geometry: z(session.declare_subscriber(keys::geometry(id)).wait())?,
        bridge_alive: z(session
            .liveliness()
            .declare_subscriber(keys::bridge_alive(id))
            .history(true)
            .wait())?,
        commands: z(session.declare_publisher(keys::command(id)).wait())?,
        token: z(session
            .liveliness()
            .declare_token(keys::controller_alive(id))
            .wait())?,
    })
}

/// One co-simulation run on a worker bridge of a pool, which serves run after run: the run's
/// keys are declared, the worker is handed the run id, and the lockstep goes to the end.
pub fn run_on(
    s: &dyn Cosimulated,
    run: u64,
    session: &zenoh::Session,
    opts: &CosimOptions,
    worker: &mut WorkerHandle,
) -> Result<RunResult, CosimError> {
    let run_id = format!("{}-{run}", opts.run_prefix);
    let fail = |step: u64, message: String| CosimError::Run {
        run,
        run_id: run_id.clone(),
        step,
        message,
    };
    let mut stepper = s.stepper(run)?;

    let views = (run as usize) < opts.views;
    let scene = s.scene_message(run, views)?;
    let Declared {
        queryable,
        states,
        timings,
        geometry,
        bridge_alive,
        commands,
        token,
    } = declare(session, &run_id, &scene)?;

    let mut geom: Option<platoon_wire::Geometry> = None;
    // Everything for the run is declared: now the worker may start it.
    worker
        .next
        .lock()
        .expect("lock")
        .set(Next::Run(run_id.clone()));

    for k in 0..=s.steps() {
        let timeout = if k == 0 {
            opts.start_timeout
        } else {
            opts.step_timeout
        };
        let sample =
            next_state(&states, &bridge_alive, worker, timeout).map_err(|m| fail(k as u64, m))?;
        let state = State::decode(&sample.payload().to_bytes())
            .map_err(|e| fail(k as u64, format!("bad state message: {e}")))?;
        let command = stepper.step(state).map_err(|e| fail(k as u64, e))?;
        if let (true, Some(live)) = (views, &opts.live) {
            // The geometry came before state 0; the views of this step as it is computed.
            if geom.is_none() {
                geom = received_geometry(&geometry);
            }
            if let (Some(g), Some((st, zeta, cmd))) = (&geom, stepper.last()) {
                let theta = cmd.map(|c| c.theta.as_slice());
                let mut views = crate::world::step_views(run, st, theta, zeta, g, s.step_length());
                views.push(crate::world::run_tracking(run, st.seq, zeta));
                live.log(
                    &views,
                    crate::world::timestamp(st.seq, s.step_length()).total_nanos(),
                );
            }
        }
        let Some(command) = command else {
            break;
        };
        z(commands
            .put(command.encode().expect("consistent lengths"))
            .wait())
        .map_err(|e| fail(k as u64, e.to_string()))?;
    }
    // The worker's timings are its last message of the run.
    let t = timings
        .recv_timeout(opts.step_timeout)
        .ok()
        .flatten()
        .ok_or_else(|| {
            fail(
                s.steps() as u64,
                "the worker bridge did not finish the run".into(),
            )
        })?;
    let timing = serde_json::from_slice::<Timing>(&t.payload().to_bytes()).ok();
    // Sent before the first state, so here long ago (only runs with views get one).
    let geometry = geom.or_else(|| received_geometry(&geometry));
    drop(token);
    drop(queryable);
    Ok(stepper.finish(timing, geometry))
}

/// The runs of a batch on a worker bridge of a pool (`cosim --batch B`): one SUMO steps them
/// together on disjoint copies of the network, and each step is one batch message per
/// direction ([`platoon_wire::encode_batch`]) with every run's state or command whole. Each
/// run has its own [`step::Stepper`], exactly as alone.
///
/// `Err` when the batch as a whole fails (the bridge gone, a timeout, a malformed batch):
/// every run of it is lost. A run that fails on its own (its stepper rejects a state) is
/// that run's `Err`; its vehicles are left to SUMO and the other runs go on to the end.
pub fn run_batch_on(
    s: &dyn Cosimulated,
    runs: &[u64],
    session: &zenoh::Session,
    opts: &CosimOptions,
    worker: &mut WorkerHandle,
) -> Result<Vec<Result<RunResult, CosimError>>, CosimError> {
    let first = runs.first().copied().unwrap_or(0);
    let batch_id = format!("{}-{first}x{}", opts.run_prefix, runs.len());
    let fail_all = |step: u64, message: String| CosimError::Run {
        run: first,
        run_id: batch_id.clone(),
        step,
        message: format!(
            "batch of runs {first}..{}: {message}",
            first + runs.len() as u64 - 1
        ),
    };
    let mut steppers = runs
        .iter()
        .map(|&r| s.stepper(r))
        .collect::<Result<Vec<_>, _>>()?;
    let mut failed: Vec<Option<CosimError>> = runs.iter().map(|_| None).collect();
    let mut scene = s.scene_message(first, false)?;
    scene.batch = runs.to_vec();
    let d = declare(session, &batch_id, &scene)?;
    worker
        .next
        .lock()
        .expect("lock")
        .set(Next::Run(batch_id.clone()));

    let n = s.followers() + 1;
    for k in 0..=s.steps() {
        let timeout = if k == 0 {
            opts.start_timeout
        } else {
            opts.step_timeout
        };
        let last = k == s.steps();
        // The step's states come in parts, each a batch message of the next consecutive runs
        // (the bridge's `link.parts`), each part answered with its commands at once: the
        // bridge reads and sends the next part while the controller computes this one's.
        let mut done = 0;
        while done < runs.len() {
            let sample = next_state(&d.states, &d.bridge_alive, worker, timeout)
                .map_err(|m| fail_all(k as u64, m))?;
            let bytes = sample.payload().to_bytes();
            let (seq, parts) = platoon_wire::decode_batch(&bytes)
                .map_err(|e| fail_all(k as u64, format!("bad batch of states: {e}")))?;
            if seq != k as u64 {
                let why = format!("states for step {seq} arrived at step {k}: lockstep broken");
                return Err(fail_all(k as u64, why));
            }
            if parts.is_empty() || parts.len() > runs.len() - done {
                let why = format!(
                    "{} states where {} of the batch's {} runs are left in the step",
                    parts.len(),
                    runs.len() - done,
                    runs.len()
                );
                return Err(fail_all(k as u64, why));
            }
            let mut out = Vec::with_capacity(parts.len());
            for (part, j) in parts.iter().zip(done..) {
                let run = runs[j];
                let state = State::decode(part).map_err(|e| {
                    fail_all(k as u64, format!("run {run}: bad state message: {e}"))
                })?;
                if state.run as u64 != run {
                    let why = format!("the state of run {} where run {run} belongs", state.run);
                    return Err(fail_all(k as u64, why));
                }
                let command = match &failed[j] {
                    None => steppers[j].step(state).unwrap_or_else(|e| {
                        failed[j] = Some(CosimError::Run {
                            run,
                            run_id: format!("{batch_id}/{run}"),
                            step: k as u64,
                            message: e,
                        });
                        None
                    }),
                    Some(_) => None,
                };
                if last {
                    continue; // the final states: nothing to command
                }
                // A failed run's vehicles are left to SUMO (NaN), to the end of the batch.
                let command = command.unwrap_or_else(|| platoon_wire::Command {
                    seq: k as u64,
                    run: run as u32,
                    speed: vec![f64::NAN; n],
                    accel: Vec::new(),
                    theta: vec![1; n],
                });
                out.push(command.encode().expect("consistent lengths"));
            }
            done += parts.len();
            if !last {
                z(d.commands
                    .put(platoon_wire::encode_batch(k as u64, &out))
                    .wait())
                .map_err(|e| fail_all(k as u64, e.to_string()))?;
            }
        }
    }
    let t = d
        .timings
        .recv_timeout(opts.step_timeout)
        .ok()
        .flatten()
        .ok_or_else(|| {
            fail_all(
                s.steps() as u64,
                "the worker bridge did not finish the batch".into(),
            )
        })?;
    let mut timing = serde_json::from_slice::<Timing>(&t.payload().to_bytes()).ok();
    if let Some(t) = &mut timing {
        t.runs = runs.len();
    }
    drop(d);
    Ok(steppers
        .into_iter()
        .zip(failed)
        .map(|(st, f)| match f {
            Some(e) => Err(e),
            // The batch's timings once, with its first run.
            None => Ok(st.finish(timing.take(), None)),
        })
        .collect())
}
