//! Zenoh's own TLS on loopback: a router listening on a tls/ endpoint with a certificate
//! generated for the test (openssl), a worker bridge and the coordinator connecting with the
//! test CA. The ensemble runs through TLS end to end.

use crate::common::{cosim_straight, scratch, spawn_router, spawn_worker, wait_for};
use std::process::Command;
use std::time::Duration;

fn openssl(dir: &std::path::Path, args: &[&str]) {
    let o = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("openssl is installed");
    assert!(
        o.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn an_ensemble_runs_over_tls() {
    let dir = scratch("tls");
    openssl(
        &dir,
        &[
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            "ca.key",
            "-out",
            "ca.pem",
            "-days",
            "2",
            "-subj",
            "/CN=platoon-test-ca",
        ],
    );
    openssl(
        &dir,
        &[
            "req",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            "server.key",
            "-out",
            "server.csr",
            "-subj",
            "/CN=localhost",
        ],
    );
    std::fs::write(
        dir.join("ext.cnf"),
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n",
    )
    .unwrap();
    openssl(
        &dir,
        &[
            "x509",
            "-req",
            "-in",
            "server.csr",
            "-CA",
            "ca.pem",
            "-CAkey",
            "ca.key",
            "-CAcreateserial",
            "-out",
            "server.pem",
            "-days",
            "2",
            "-extfile",
            "ext.cnf",
        ],
    );
    let p = |f: &str| dir.join(f).to_str().unwrap().to_string();
    std::fs::write(
        dir.join("router.json5"),
        format!(
            r#"{{ transport: {{ link: {{ tls: {{ listen_private_key: "{}", listen_certificate: "{}" }} }} }} }}"#,
            p("server.key"),
            p("server.pem")
        ),
    )
    .unwrap();
    let (router, endpoint) = spawn_router("tls/127.0.0.1:0", &["--config", &p("router.json5")]);
    let port = endpoint.rsplit(':').next().unwrap().to_string();
    std::fs::write(
        dir.join("client.json5"),
        format!(
            r#"{{ mode: "client", connect: {{ endpoints: ["tls/localhost:{port}"] }}, scouting: {{ multicast: {{ enabled: false }} }},
               transport: {{ link: {{ tls: {{ root_ca_certificate: "{}" }} }} }} }}"#,
            p("ca.pem")
        ),
    )
    .unwrap();
    let pool = format!("tls-{}", std::process::id());
    let (worker, log) = spawn_worker(&pool, &["--zenoh-config", &p("client.json5")]);
    wait_for(&log, Duration::from_secs(30), |l| l.contains("ready"))
        .expect("the worker joins over TLS");
    let out_dir = dir.join("out");
    let o = cosim_straight()
        .args([
            "--runs",
            "3",
            "--zenoh-config",
            &p("client.json5"),
            "--external-workers",
            "--pool",
            &pool,
        ])
        .args(["--out", out_dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 3);
    drop(worker);
    drop(router);
}

/// Zenoh's user/password authentication on the router: a worker with a known user and
/// password joins and serves an ensemble; one with a wrong password is refused (exit code 4,
/// "cannot open a Zenoh session").
#[test]
fn user_and_password_admit_only_known_users() {
    let dir = scratch("usrpwd");
    std::fs::write(dir.join("users.txt"), "coordinator:s3cret\nworker:w0rk\n").unwrap();
    let p = |f: &str| dir.join(f).to_str().unwrap().to_string();
    std::fs::write(
        dir.join("router.json5"),
        format!(
            r#"{{ transport: {{ auth: {{ usrpwd: {{ dictionary_file: "{}" }} }} }} }}"#,
            p("users.txt")
        ),
    )
    .unwrap();
    let (router, endpoint) = spawn_router("tcp/127.0.0.1:0", &["--config", &p("router.json5")]);
    let client = |name: &str, user: &str, password: &str| {
        std::fs::write(
            dir.join(name),
            format!(
                r#"{{ mode: "client", connect: {{ endpoints: ["{endpoint}"] }}, scouting: {{ multicast: {{ enabled: false }} }},
                   transport: {{ auth: {{ usrpwd: {{ user: "{user}", password: "{password}" }} }} }} }}"#
            ),
        )
        .unwrap();
        p(name)
    };
    let pool = format!("usrpwd-{}", std::process::id());
    // The wrong password: refused.
    let (mut wrong, _) = spawn_worker(
        &pool,
        &["--zenoh-config", &client("wrong.json5", "worker", "guess")],
    );
    let end = std::time::Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = wrong.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            std::time::Instant::now() < end,
            "a worker with a wrong password kept waiting"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(4));
    // The right one: it serves the ensemble.
    let (worker, log) = spawn_worker(
        &pool,
        &["--zenoh-config", &client("worker.json5", "worker", "w0rk")],
    );
    wait_for(&log, Duration::from_secs(30), |l| l.contains("ready"))
        .expect("the known worker joins");
    let out_dir = dir.join("out");
    let o = cosim_straight()
        .args([
            "--runs",
            "2",
            "--zenoh-config",
            &client("coordinator.json5", "coordinator", "s3cret"),
        ])
        .args([
            "--external-workers",
            "--pool",
            &pool,
            "--out",
            out_dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    drop(worker);
    drop(router);
}
