//! `contract/swarm.h` is what cbindgen makes of libswarm's source (regenerate with
//! `SWARM_UPDATE_HEADER=1 cargo test --release -p swarm-c --test header`), and it compiles, with
//! `contract/swarm_msgs.h`, as C11 and as C++17 without a warning.

use std::path::PathBuf;
use std::process::Command;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn contract_dir() -> PathBuf {
    crate_dir().parent().unwrap().join("contract")
}

fn generated() -> String {
    let dir = crate_dir();
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("cbindgen.toml reads");
    let mut b = cbindgen::Builder::new().with_config(config);
    for f in ["lib.rs", "ports.rs", "sample.rs"] {
        b = b.with_src(dir.join("src").join(f));
    }
    let mut out = Vec::new();
    b.generate().expect("cbindgen generates the header").write(&mut out);
    String::from_utf8(out).expect("the header is UTF-8")
}

#[test]
fn the_committed_header_is_what_cbindgen_generates() {
    let want = generated();
    let path = contract_dir().join("swarm.h");
    if std::env::var_os("SWARM_UPDATE_HEADER").is_some() {
        std::fs::write(&path, &want).unwrap();
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "{} differs from what cbindgen generates from libswarm/src: regenerate it with \
         `SWARM_UPDATE_HEADER=1 cargo test --release -p swarm-c --test header` and commit it",
        path.display()
    );
    // the payloads are swarm_msgs.h's, never declared twice
    for t in ["SwarmTruth", "SwarmOdometry", "SwarmNeighbors", "SwarmCommand", "SwarmRunInfo"] {
        assert!(!want.contains(&format!("struct {t} {{")), "{t} is declared in swarm.h");
    }
    assert!(want.contains("#include \"swarm_msgs.h\""));
}

fn compiles(compiler: &str, args: &[&str]) {
    let probe = std::env::temp_dir().join(format!("swarm-h-probe-{}-{compiler}.c", std::process::id()));
    std::fs::write(
        &probe,
        "#include \"swarm.h\"\nint main(void) { return swarm_status_name(SWARM_STATUS_OK) == 0; }\n",
    )
    .unwrap();
    let out = Command::new(compiler)
        .args(args)
        .arg("-I")
        .arg(contract_dir())
        .arg("-fsyntax-only")
        .arg("-Wall")
        .arg("-Wextra")
        .arg("-Werror")
        .arg(&probe)
        .output()
        .unwrap_or_else(|e| panic!("{compiler} does not run ({e}): scripts/test-deps installs it"));
    let _ = std::fs::remove_file(&probe);
    assert!(out.status.success(), "{compiler} {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_header_compiles_as_c11_and_as_cpp17() {
    compiles("gcc", &["-std=c11", "-x", "c"]);
    compiles("g++", &["-std=c++17", "-x", "c++"]);
}
