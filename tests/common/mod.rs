//! What the process-level tests share: the real binary, run to completion.

use std::ffi::OsStr;
use std::process::{Child, Command, Output, Stdio};

/// Runs `updraft ARGS` (no standard input) to completion — the child is always waited
/// for — and fails the test with its status and stderr unless it succeeded.
#[allow(dead_code)]
pub fn updraft<S: AsRef<OsStr>>(args: &[S]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_updraft"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("updraft runs");
    let shown: Vec<_> = args.iter().map(|a| a.as_ref().to_string_lossy()).collect();
    assert!(
        out.status.success(),
        "updraft {shown:?}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A scratch path under the system temp dir, unique to this test process (the file is
/// removed first).
#[allow(dead_code)]
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("updraft-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    let _ = std::fs::remove_dir_all(&p);
    p
}

/// A bus name unique to this test process and `tag`.
#[allow(dead_code)]
pub fn bus(tag: &str) -> String {
    format!("t-{tag}-{}", std::process::id())
}

/// Sends `sig` (a name as `kill -s` takes it: `URG`, `TERM`, …) to `pid`.
#[allow(dead_code)]
pub fn signal(pid: u32, sig: &str) {
    let st = Command::new("kill")
        .args(["-s", sig, &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(st.success(), "kill -s {sig} {pid}: {st}");
}

/// A running `updraft ARGS` whose stderr is read line by line; killed and reaped on
/// drop whatever happens.
#[allow(dead_code)]
pub struct Bench {
    child: Option<std::process::Child>,
    lines: std::sync::mpsc::Receiver<String>,
    all: std::sync::Arc<std::sync::Mutex<String>>,
    stdout: Option<std::process::ChildStdout>,
}

#[allow(dead_code)]
impl Bench {
    pub fn start<S: AsRef<OsStr>>(args: &[S]) -> Bench {
        let mut child = Command::new(env!("CARGO_BIN_EXE_updraft"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("updraft runs");
        let stderr = child.stderr.take().expect("stderr piped");
        let stdout = child.stdout.take();
        let (tx, lines) = std::sync::mpsc::channel();
        let all = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        let all2 = all.clone();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                all2.lock().unwrap().push_str(&format!("{line}\n"));
                let _ = tx.send(line);
            }
        });
        Bench {
            child: Some(child),
            lines,
            all,
            stdout,
        }
    }

    /// The launcher's pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// Waits for a stderr line containing `needle` (panics, the child killed, if the
    /// stream ends first) and returns it.
    pub fn wait_for_line(&self, needle: &str) -> String {
        loop {
            match self.lines.recv_timeout(std::time::Duration::from_secs(120)) {
                Ok(l) if l.contains(needle) => return l,
                Ok(_) => {}
                Err(e) => panic!(
                    "no stderr line with {needle:?} ({e}); so far:\n{}",
                    self.all.lock().unwrap()
                ),
            }
        }
    }

    /// The pid of component `name` from the launcher's `started NAME (pid N)` lines
    /// (all of which come before `all ... connected`).
    pub fn component_pid(&self, name: &str) -> u32 {
        let all = self.all.lock().unwrap().clone();
        let line = all
            .lines()
            .find(|l| l.contains(&format!("started {name} (pid ")))
            .unwrap_or_else(|| panic!("no pid of {name} in:\n{all}"));
        line.rsplit("(pid ")
            .next()
            .and_then(|s| s.trim_end_matches(')').parse().ok())
            .unwrap_or_else(|| panic!("bad pid line {line:?}"))
    }

    /// Waits for the exit; returns status, stdout and the whole stderr.
    pub fn finish(mut self) -> (std::process::ExitStatus, String, String) {
        use std::io::Read;
        let mut out = String::new();
        if let Some(mut s) = self.stdout.take() {
            let _ = s.read_to_string(&mut out);
        }
        let status = self.child.take().expect("running").wait().expect("wait");
        while self
            .lines
            .recv_timeout(std::time::Duration::from_secs(5))
            .is_ok()
        {}
        let err = self.all.lock().unwrap().clone();
        (status, out, err)
    }
}

impl Drop for Bench {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `Some(reason)` if `python3` cannot import `modules` (a comma-separated list, as in
/// an `import` statement) here; the Python-side tests then skip, or fail under
/// `UPDRAFT_REQUIRE_PYTHON=1`.
#[allow(dead_code)]
pub fn python_missing(modules: &str) -> Option<String> {
    match Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
    {
        Err(e) => Some(format!("python3 not runnable: {e}")),
        Ok(o) if !o.status.success() => Some(format!(
            "python modules missing: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Ok(_) => None,
    }
}

/// A child killed and reaped on drop (a process the test drives itself).
#[allow(dead_code)]
pub struct Guard(pub Option<Child>);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The number just before `what` in a report line (`"... 12 frames; refused: 3 ..."`).
#[allow(dead_code)]
pub fn count_before(line: &str, what: &str) -> u64 {
    let i = line
        .find(what)
        .unwrap_or_else(|| panic!("{what} in {line}"));
    line[..i]
        .split_whitespace()
        .last()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count before {what} in {line}"))
}
