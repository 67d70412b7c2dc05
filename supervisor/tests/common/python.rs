//! A Python interpreter with the packages the tests use (the Python driver's, the
//! MuJoCo driver's, and the independent MCAP reader's), provisioned by the tests themselves, so
//! `cargo test --workspace` needs only the Rust toolchain and python3.
//!
//! The system `python3` is taken when it already has exactly the versions pinned in
//! [`REQUIREMENTS`]. Otherwise a venv under the cargo target dir
//! (`<target>/py-venv`) is built from that file, once: under a file lock, so test
//! binaries running in parallel wait for one build instead of racing, and stamped with
//! the requirements it was built from, so a changed pin rebuilds it. A python3 whose
//! `venv` cannot install pip (Debian's python3 without python3-venv has no ensurepip)
//! gets a venv without pip, and pip is bootstrapped from its wheel: fetched from the
//! package index's simple page, checked against a pinned sha256, and run as a zip.
//! Provisioning that fails panics with what failed: no test is skipped.

use std::fs::File;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The pip that bootstraps a venv without ensurepip, and its wheel's sha256.
const PIP_WHEEL: &str = "pip-26.3-py3-none-any.whl";
const PIP_SHA256: &str = "f3b60b20ffaadd4415ed7957212a38ac63fa4c5fa375bd0f4a797777940fad13";

/// The interpreter to run the Python driver with; provisions it on first use.
pub fn interpreter() -> &'static Path {
    static PYTHON: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    match PYTHON.get_or_init(provision) {
        Ok(p) => p,
        Err(e) => {
            panic!("could not provide a Python with the packages of {}:\n{e}", REQUIREMENTS.join(" and "))
        }
    }
}

/// The requirements files, from the repository's root: one venv serves them all.
pub const REQUIREMENTS: [&str; 3] =
    ["drivers/python/requirements.txt", "drivers/mujoco/requirements.txt", "scripts/requirements.txt"];

fn requirements() -> Vec<PathBuf> {
    REQUIREMENTS.iter().map(|r| Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(r)).collect()
}

/// `name==version` of every requirement; anything unpinned is an error.
fn pins(text: &str) -> Result<Vec<(String, String)>, String> {
    let mut pins = Vec::new();
    for line in text.lines().map(|l| l.split('#').next().unwrap_or("").trim()).filter(|l| !l.is_empty()) {
        match line.split_once("==") {
            Some((name, version)) if !name.trim().is_empty() && !version.trim().is_empty() => {
                pins.push((name.trim().to_string(), version.trim().to_string()))
            }
            _ => return Err(format!("requirements.txt: `{line}` is not pinned as name==version")),
        }
    }
    Ok(pins)
}

/// Prints `name version` for each argument (a distribution's name), `name -` when it is
/// not installed; then the interpreter's path.
const PROBE: &str = r#"
import importlib.metadata as m, sys
for n in sys.argv[1:]:
    try:
        print(n, m.version(n))
    except Exception:
        print(n, "-")
print(sys.executable)
"#;

/// The interpreter's own path if it imports exactly the pinned versions.
fn has_pins(python: &Path, pins: &[(String, String)]) -> Option<PathBuf> {
    let o = Command::new(python).arg("-c").arg(PROBE).args(pins.iter().map(|(n, _)| n)).output().ok()?;
    let out = String::from_utf8_lossy(&o.stdout);
    let mut lines = out.lines();
    let found: Vec<(String, String)> = lines
        .by_ref()
        .take(pins.len())
        .filter_map(|l| l.split_once(' ').map(|(n, v)| (n.to_string(), v.to_string())))
        .collect();
    let exe = lines.next()?;
    (o.status.success() && found == pins).then(|| PathBuf::from(exe))
}

fn provision() -> Result<PathBuf, String> {
    let req = requirements();
    let mut text = String::new();
    for r in &req {
        text += &std::fs::read_to_string(r).map_err(|e| format!("reading {}: {e}", r.display()))?;
    }
    let pins = pins(&text)?;
    let with_r: Vec<&std::ffi::OsStr> = req.iter().flat_map(|r| ["-r".as_ref(), r.as_os_str()]).collect();
    let system = Path::new("python3");
    if let Some(exe) = has_pins(system, &pins) {
        return Ok(exe);
    }

    // CARGO_TARGET_TMPDIR is `<target>/tmp`.
    let target = Path::new(env!("CARGO_TARGET_TMPDIR")).parent().ok_or("no target dir")?.to_path_buf();
    let venv = target.join("py-venv");
    let python = venv.join("bin/python");
    let stamp = venv.join("ccs-requirements.txt");
    std::fs::create_dir_all(&target).map_err(|e| format!("creating {}: {e}", target.display()))?;
    let lock_path = target.join("py-venv.lock");
    let lock = File::create(&lock_path).map_err(|e| format!("creating {}: {e}", lock_path.display()))?;
    // Blocks until another test binary's build is done; released when `lock` closes.
    // SAFETY: flock on a descriptor this function owns for the whole build.
    if unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) } != 0 {
        return Err(format!("locking {}: {}", lock_path.display(), std::io::Error::last_os_error()));
    }
    if std::fs::read_to_string(&stamp).is_ok_and(|s| s == text) {
        if let Some(exe) = has_pins(&python, &pins) {
            return Ok(exe);
        }
    }

    eprintln!("provisioning {} from {} (once)", venv.display(), REQUIREMENTS.join(" and "));
    match std::fs::remove_dir_all(&venv) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(format!("removing the old {}: {e}", venv.display()))
        }
        _ => {}
    }
    let with_pip = run(Command::new(system).args(["-m", "venv"]).arg(&venv));
    let install = if with_pip.is_ok() {
        run(Command::new(&python).args(["-m", "pip", "install", "--no-input"]).args(&with_r))
    } else {
        // No ensurepip: a bare venv, and pip from its wheel (a wheel runs as a zip).
        let _ = std::fs::remove_dir_all(&venv);
        run(Command::new(system).args(["-m", "venv", "--without-pip"]).arg(&venv)).map_err(|e| {
            format!("python3 -m venv failed with pip ({}) and without:\n{e}", with_pip.unwrap_err())
        })?;
        let wheel = target.join(PIP_WHEEL);
        run(Command::new(&python).arg("-c").arg(FETCH_WHEEL).args([PIP_WHEEL, PIP_SHA256]).arg(&wheel))?;
        run(Command::new(&python)
            .arg(wheel.join("pip"))
            .args(["install", "--no-input"])
            .arg(&wheel)
            .args(&with_r))
    };
    install.map_err(|e| format!("installing the requirements into {}:\n{e}", venv.display()))?;
    let exe = has_pins(&python, &pins).ok_or_else(|| {
        format!("{} does not import the pinned versions after installing them", python.display())
    })?;
    std::fs::write(&stamp, &text).map_err(|e| format!("writing {}: {e}", stamp.display()))?;
    Ok(exe)
}

/// Downloads wheel `argv[1]` from the index's simple page of pip into `argv[3]`, checked
/// against sha256 `argv[2]`; honours PIP_INDEX_URL like pip does. Standard library only.
const FETCH_WHEEL: &str = r##"
import hashlib, html, os, re, sys, urllib.parse, urllib.request
name, sha, dest = sys.argv[1:4]
if os.path.exists(dest) and hashlib.sha256(open(dest, "rb").read()).hexdigest() == sha:
    sys.exit(0)
index = os.environ.get("PIP_INDEX_URL", "https://pypi.org/simple/").rstrip("/") + "/pip/"
page = urllib.request.urlopen(index, timeout=120).read().decode()
links = [urllib.parse.urljoin(index, html.unescape(h)) for h in re.findall(r'href="([^"]+)"', page)]
url = next((l.split("#")[0] for l in links if urllib.parse.urlsplit(l).path.endswith("/" + name)), None)
if url is None:
    sys.exit(f"{name} is not listed on {index}")
data = urllib.request.urlopen(url, timeout=300).read()
got = hashlib.sha256(data).hexdigest()
if got != sha:
    sys.exit(f"{url}: sha256 {got}, expected {sha}")
with open(dest + ".part", "wb") as f:
    f.write(data)
os.replace(dest + ".part", dest)
"##;

/// Runs `cmd`; on failure, the command and the tail of what it printed.
fn run(cmd: &mut Command) -> Result<Output, String> {
    let what = format!("{cmd:?}");
    let o = cmd.output().map_err(|e| format!("{what}: {e}"))?;
    if o.status.success() {
        return Ok(o);
    }
    let tail = |b: &[u8]| {
        let s = String::from_utf8_lossy(b).into_owned();
        let lines: Vec<&str> = s.lines().collect();
        lines[lines.len().saturating_sub(30)..].join("\n")
    };
    Err(format!("{what}: {}\n{}\n{}", o.status, tail(&o.stdout), tail(&o.stderr)))
}
