//! Helpers: run the built `platoon` binary, find the repository's files.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// The project's Python (`.venv`, with the bridge and the test readers).
pub fn python() -> PathBuf {
    let py = root().join(".venv/bin/python");
    assert!(
        py.exists(),
        "{} is missing: run `bash tools/setup-venv.sh` (tests/run.sh does)",
        py.display()
    );
    py
}

/// `platoon ARGS...`, run from the repository root.
pub fn platoon(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_platoon"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the platoon binary runs")
}

/// `platoon <verb> <scene> --out DIR [args...]`, the scene relative to the repository root.
pub fn run_scene(verb: &str, scene: &str, dir: &Path, args: &[&str]) -> Output {
    let file = root().join(scene);
    let mut all = vec![verb, file.to_str().unwrap(), "--out", dir.to_str().unwrap()];
    all.extend_from_slice(args);
    platoon(&all)
}

/// [`run_scene`], which must succeed.
pub fn run_ok(verb: &str, scene: &str, dir: &Path, args: &[&str]) {
    let out = run_scene(verb, scene, dir, args);
    assert!(
        out.status.success(),
        "{verb} {scene}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `platoon analyze FILE --json`, parsed.
pub fn analyze_json(file: &Path) -> serde_json::Value {
    let out = platoon(&["analyze", file.to_str().unwrap(), "--json"]);
    assert!(
        out.status.success(),
        "{}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("analyze --json prints JSON")
}

/// A fresh, empty folder under the target directory.
pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Kills the process when the test ends, however it ends.
pub struct Killed(pub Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The lines a child writes to a pipe, as they come.
pub fn lines(pipe: impl std::io::Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The first line that satisfies `want`, within `timeout`.
pub fn wait_for(
    rx: &mpsc::Receiver<String>,
    timeout: Duration,
    want: impl Fn(&str) -> bool,
) -> Option<String> {
    let end = Instant::now() + timeout;
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        match rx.recv_timeout(left) {
            Ok(l) if want(&l) => return Some(l),
            Ok(_) => continue,
            Err(_) => return None,
        }
    }
    None
}

/// `platoon router --listen <listen> [args]`, and the endpoint it printed (port 0 resolved).
pub fn spawn_router(listen: &str, args: &[&str]) -> (Killed, String) {
    let mut router = Killed(
        Command::new(env!("CARGO_BIN_EXE_platoon"))
            .args(["router", "--listen", listen])
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    let out = lines(router.0.stdout.take().unwrap());
    let scheme = listen.split('/').next().unwrap().to_string();
    let line = wait_for(&out, Duration::from_secs(20), |l| {
        l.contains(&format!("{scheme}/127.0.0.1:"))
    })
    .expect("the router prints where it listens");
    let endpoint = line.rsplit(' ').next().unwrap().to_string();
    (router, endpoint)
}

/// `python -m platoon_bridge --worker --pool <pool> [args]` from the project's `.venv`, with
/// the lines of its standard error.
pub fn spawn_worker(pool: &str, args: &[&str]) -> (Killed, mpsc::Receiver<String>) {
    let python = root().join(".venv/bin/python");
    assert!(python.exists(), "run tools/setup-venv.sh first");
    let mut child = Killed(
        Command::new(python)
            .args(["-m", "platoon_bridge", "--worker", "--pool", pool])
            .args(args)
            .current_dir(root())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let log = lines(child.0.stderr.take().unwrap());
    (child, log)
}

/// `platoon cosim <the straight road scene>`, run from the repository root; the caller adds
/// the rest of the arguments.
pub fn cosim_straight() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_platoon"));
    c.arg("cosim")
        .arg(root().join("sumo_scenarios/straight/straight.toml"))
        .current_dir(root());
    c
}

/// A 64-bit LCG (Knuth's MMIX constants): test inputs that depend on nothing but a seed.
pub struct Lcg(pub u64);

impl Lcg {
    /// The next state, whole.
    pub fn step(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0
    }
    /// The state's top 31 bits.
    pub fn next(&mut self) -> u64 {
        self.step() >> 33
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    /// A uniform number in `[0, 1)` from the state's top 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.step() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Every file of `names` in each of `dirs[1..]` byte-identical to the one in `dirs[0]`: the same
/// results whatever the batch size or the worker count.
pub fn assert_same_files(dirs: &[PathBuf], names: &[&str]) {
    for dir in &dirs[1..] {
        for name in names {
            assert!(
                std::fs::read(dirs[0].join(name)).unwrap()
                    == std::fs::read(dir.join(name)).unwrap(),
                "{name} of {} differs from {}",
                dir.display(),
                dirs[0].display()
            );
        }
    }
}
