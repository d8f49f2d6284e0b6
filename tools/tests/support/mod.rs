//! Shared helpers of the multi-process tests: build the process binaries once, unique domains,
//! and checks that nothing is left behind.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::OnceLock;

/// Directory of the process binaries of the profile these tests were built with; builds them
/// first (`cargo test` builds only the binaries of the package under test).
pub fn bin_dir() -> PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test exe");
        // target/<profile>/deps/<test> → target/<profile>
        let dir = exe.parent().and_then(|d| d.parent()).expect("target dir").to_path_buf();
        let release = dir.file_name().is_some_and(|n| n == "release");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = std::process::Command::new(cargo);
        cmd.args(["build", "--bins", "-p", "swarm-world", "-p", "swarm-relative-sensor", "-p", "swarm-robot-agent"]);
        if release {
            cmd.arg("--release");
        }
        let st = cmd.status().expect("cargo build runs");
        assert!(st.success(), "building the process binaries failed");
        for b in ["world", "relative_sensor", "robot_agent"] {
            assert!(dir.join(b).is_file(), "{} missing after the build", dir.join(b).display());
        }
        dir
    })
    .clone()
}

/// A domain name unique to this test process and `tag`.
pub fn domain(tag: &str) -> String {
    // short: domain names are limited (ipc::MAX_DOMAIN_LEN) by the Unix socket path length
    let h = tag.bytes().fold(0xcbf29ce484222325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3));
    format!("t{}-{:08x}", std::process::id(), h as u32)
}

/// A fresh run directory.
pub fn run_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarm-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Processes (other than us) whose command line mentions `needle`.
pub fn processes_mentioning(needle: &str) -> Vec<String> {
    let me = std::process::id().to_string();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if !name.chars().all(|c| c.is_ascii_digit()) || name == me {
            continue;
        }
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) {
                out.push(format!("{name}: {cmd}"));
            }
        }
    }
    out
}

/// A Python interpreter with the `iceoryx2` package at the runtime's exact version, in a venv
/// under `target/` made on first use: `python3 -m venv` (installing Debian's `python3-venv` with
/// apt-get if the module is missing) and `pip install iceoryx2==0.10.0` from PyPI.
pub fn python_with_iceoryx2() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        use std::process::Command;
        let version = swarm_runtime::contract::ICEORYX2_VERSION;
        let target = bin_dir().parent().expect("target dir").to_path_buf();
        let venv = target.join(format!("py-iceoryx2-{version}"));
        let py = venv.join("bin").join("python");
        let check = |py: &std::path::Path| {
            Command::new(py)
                .args([
                    "-c",
                    &format!("import iceoryx2, importlib.metadata as m; assert m.version('iceoryx2') == '{version}'"),
                ])
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if check(&py) {
            return py;
        }
        let make_venv = || Command::new("python3").arg("-m").arg("venv").arg(&venv).status().is_ok_and(|s| s.success());
        if !make_venv() {
            // Debian ships the venv module separately
            let _ = Command::new("apt-get").arg("update").status();
            let st = Command::new("apt-get").args(["install", "-y", "python3-venv"]).status();
            assert!(st.is_ok_and(|s| s.success()), "python3 -m venv failed and apt-get install python3-venv too");
            assert!(make_venv(), "python3 -m venv {} failed", venv.display());
        }
        let st = Command::new(&py)
            .args(["-m", "pip", "install", "--disable-pip-version-check", "-q", &format!("iceoryx2=={version}")])
            .status()
            .expect("pip runs");
        assert!(st.success(), "pip install iceoryx2=={version} failed");
        assert!(check(&py), "iceoryx2 {version} is not importable from {}", py.display());
        py
    })
    .clone()
}
