//! A small harness for the integration tests: a temporary project directory with
//! the repository's pipelines, and a way to run the real `lp` binary in it.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

pub const LP: &str = env!("CARGO_BIN_EXE_lp");

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A temporary project: `pipelines/` copied from the repo, configs written by the test.
pub struct Project {
    pub dir: PathBuf,
}

static COUNTER: AtomicUsize = AtomicUsize::new(0);

impl Project {
    pub fn new(name: &str) -> Project {
        let dir = std::env::temp_dir().join(format!(
            "lp-test-{name}-{}-{}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("pipelines")).unwrap();
        std::fs::create_dir_all(dir.join("configs")).unwrap();
        for e in std::fs::read_dir(repo().join("pipelines")).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), dir.join("pipelines").join(e.file_name())).unwrap();
        }
        Project { dir }
    }

    pub fn write(&self, rel: &str, text: &str) -> PathBuf {
        let p = self.dir.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
        p
    }

    pub fn cmd(&self, args: &[&str]) -> Command {
        let mut c = Command::new(LP);
        c.args(args).current_dir(&self.dir).stdin(Stdio::null());
        c
    }

    pub fn lp(&self, args: &[&str]) -> Run {
        Run(self.cmd(args).output().expect("lp runs"))
    }

    /// [`Project::lp`] with one environment variable set.
    pub fn lp_env(&self, args: &[&str], (key, value): (&str, &str)) -> Run {
        Run(self.cmd(args).env(key, value).output().expect("lp runs"))
    }

    pub fn objects(&self) -> Vec<String> {
        let dir = self.dir.join("artifacts/objects");
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .map(|rd| {
                rd.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }

    /// The key of each stage, from `lp status --json`.
    pub fn keys(&self, config: &str, sets: &[&str]) -> Vec<(String, String, String)> {
        let mut args = vec!["status", config, "--json"];
        for s in sets {
            args.push("--set");
            args.push(s);
        }
        let r = self.lp(&args);
        r.ok();
        let v: serde_json::Value = serde_json::from_str(&r.stdout()).unwrap();
        v["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                (
                    s["stage"].as_str().unwrap().to_string(),
                    s["key"].as_str().unwrap().to_string(),
                    s["state"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    }

    pub fn artifact_bytes(&self, key: &str) -> Vec<(String, Vec<u8>)> {
        let dir = self.dir.join("artifacts/objects").join(key);
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".parquet"))
            .map(|e| {
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    }
}

impl Drop for Project {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

pub struct Run(pub Output);

impl Run {
    pub fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.0.stdout).into_owned()
    }
    pub fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.0.stderr).into_owned()
    }
    pub fn code(&self) -> i32 {
        self.0.status.code().unwrap_or(-1)
    }
    #[track_caller]
    pub fn ok(&self) -> &Self {
        assert!(
            self.0.status.success(),
            "lp failed ({}):\nstdout:\n{}\nstderr:\n{}",
            self.code(),
            self.stdout(),
            self.stderr()
        );
        self
    }
    /// Asserts a clean failure: the exit code, no panic, and a message containing `needle`.
    #[track_caller]
    pub fn fails(&self, code: i32, needle: &str) -> &Self {
        let err = self.stderr();
        assert_eq!(
            self.code(),
            code,
            "stdout:\n{}\nstderr:\n{err}",
            self.stdout()
        );
        assert!(!err.contains("panicked"), "lp panicked:\n{err}");
        assert!(err.contains(needle), "expected {needle:?} in:\n{err}");
        self
    }
}

/// The Python with the reference libraries (tests/python/requirements.txt).
/// A cross-check never passes without checking: without `LP_PYTHON` it fails,
/// saying how to run it.
#[track_caller]
pub fn python() -> PathBuf {
    match std::env::var_os("LP_PYTHON") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => panic!(
            "LP_PYTHON is not set: this test checks lp against Python reference libraries. \
             Run the tests with ./scripts/test (it creates the venv), or set LP_PYTHON to a \
             Python with tests/python/requirements.txt installed"
        ),
    }
}

/// A running `lp` whose stderr lines arrive as they are written.
pub struct Child {
    pub child: std::process::Child,
    rx: std::sync::mpsc::Receiver<String>,
    pub seen: Vec<String>,
}

impl Child {
    /// Waits for a stderr line containing `needle`; false on timeout or exit.
    pub fn wait_for(&mut self, needle: &str, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            match self.rx.recv_timeout(Duration::from_millis(20)) {
                Ok(line) => {
                    let hit = line.contains(needle);
                    self.seen.push(line);
                    if hit {
                        return true;
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return false,
            }
        }
        false
    }

    /// Waits for the process to end (killing it and failing the test if it does
    /// not within `timeout`: a hang is a failure); returns the exit code and all
    /// of stderr.
    #[track_caller]
    pub fn finish(mut self, timeout: Duration) -> (i32, String) {
        let t0 = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                while let Ok(line) = self.rx.recv_timeout(Duration::from_millis(200)) {
                    self.seen.push(line);
                }
                return (status.code().unwrap_or(-1), self.seen.join("\n"));
            }
            if t0.elapsed() > timeout {
                let _ = self.child.kill();
                panic!(
                    "lp did not finish within {timeout:?} (hung?); stderr so far:\n{}",
                    self.seen.join("\n")
                );
            }
            while let Ok(line) = self.rx.try_recv() {
                self.seen.push(line);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Project {
    /// Starts `lp` with its stderr read line by line (progress in plain-line mode).
    pub fn spawn(&self, args: &[&str]) -> Child {
        use std::io::BufRead;
        let mut child = self
            .cmd(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("lp starts");
        let err = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Child {
            child,
            rx,
            seen: Vec::new(),
        }
    }
}

/// One row of an evaluate metrics table.
#[derive(Debug, Clone)]
pub struct MetricRow {
    pub method: String,
    pub surrogate: String,
    pub list_size: u32,
    pub split: String,
    pub mean_loss: f64,
    pub solved_fraction: f64,
}

impl Project {
    /// The path of a stage's artifact directory.
    pub fn artifact_dir(&self, config: &str, stage: &str, sets: &[&str]) -> PathBuf {
        let key = self
            .keys(config, sets)
            .into_iter()
            .find(|s| s.0 == stage)
            .unwrap_or_else(|| panic!("no stage {stage}"))
            .1;
        self.dir.join("artifacts/objects").join(key)
    }

    /// The evaluate metrics of a config, read with lp's own Parquet reader.
    pub fn metrics(&self, config: &str, sets: &[&str]) -> Vec<MetricRow> {
        let dir = self.artifact_dir(config, "evaluate", sets);
        let (t, _) =
            lp::io::read_parquet(std::fs::read(dir.join("data.parquet")).unwrap()).unwrap();
        let (m, s, k, sp) = (
            t.str("method").unwrap(),
            t.str("surrogate").unwrap(),
            t.u32("list_size").unwrap(),
            t.str("split").unwrap(),
        );
        let (ml, sf) = (
            t.f64("mean_loss").unwrap(),
            t.f64("solved_fraction").unwrap(),
        );
        (0..m.len())
            .map(|r| MetricRow {
                method: m[r].clone(),
                surrogate: s[r].clone(),
                list_size: k[r],
                split: sp[r].clone(),
                mean_loss: ml[r],
                solved_fraction: sf[r],
            })
            .collect()
    }

    /// Every object under `artifacts/objects` is complete (has its manifest).
    #[track_caller]
    pub fn assert_objects_complete(&self) {
        for key in self.objects() {
            let manifest = self
                .dir
                .join("artifacts/objects")
                .join(&key)
                .join("manifest.json");
            assert!(manifest.is_file(), "incomplete object {key}");
        }
    }

    /// Whether another process holds a key's lock right now.
    pub fn lock_is_held(&self, key: &str) -> bool {
        let path = self.dir.join(format!("artifacts/locks/{key}.lock"));
        let Ok(f) = std::fs::OpenOptions::new().write(true).open(path) else {
            return false;
        };
        match f.try_lock() {
            Ok(()) => false,
            Err(std::fs::TryLockError::WouldBlock) => true,
            Err(e) => panic!("{e:?}"),
        }
    }

    /// Symlinks a repository folder (e.g. `data`) into the project.
    pub fn link_repo(&self, rel: &str) {
        std::os::unix::fs::symlink(repo().join(rel), self.dir.join(rel)).unwrap();
    }

    /// Copies a repository config into the project.
    pub fn copy_config(&self, rel: &str) {
        let text = std::fs::read_to_string(repo().join(rel)).unwrap();
        self.write(rel, &text);
    }
}

/// The mean loss of (method, surrogate) at a list size on a split.
pub fn loss(rows: &[MetricRow], method: &str, surrogate: &str, k: u32, split: &str) -> f64 {
    rows.iter()
        .find(|r| {
            r.method == method && r.surrogate == surrogate && r.list_size == k && r.split == split
        })
        .unwrap_or_else(|| panic!("no metric {method}/{surrogate}/{k}/{split}"))
        .mean_loss
}

/// A report's PNG decoded with the `png` crate: width, height and row-major RGB8
/// pixels; panics unless it is an 8-bit RGB image.
pub fn read_png(path: &std::path::Path) -> (usize, usize, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::Cursor::new(&bytes))
        .read_info()
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut buf).unwrap();
    assert_eq!(
        (frame.color_type, frame.bit_depth),
        (png::ColorType::Rgb, png::BitDepth::Eight),
        "{}",
        path.display()
    );
    buf.truncate(frame.buffer_size());
    (frame.width as usize, frame.height as usize, buf)
}

/// Checks a chart PNG: it decodes to `width` x a height in `heights`, and the
/// middle of the image (the centre half of each side, inside the plotting area of a
/// chart or a panel grid) holds at least `min_ink` chromatic pixels (series'
/// colours: the background, grid, axes and text are grey). Returns the pixels.
#[track_caller]
pub fn assert_chart(
    path: &std::path::Path,
    width: usize,
    heights: std::ops::RangeInclusive<usize>,
    min_ink: usize,
) -> Vec<u8> {
    let (w, h, px) = read_png(path);
    assert!(
        w == width && heights.contains(&h),
        "{}: {w}x{h}, expected {width} x {heights:?}",
        path.display()
    );
    let ink = chromatic(&px, w, (w / 4..3 * w / 4, h / 4..3 * h / 4), |_| true);
    assert!(
        ink >= min_ink,
        "{}: {ink} chromatic pixels in the middle, expected at least {min_ink} (blank?)",
        path.display()
    );
    px
}

/// Pixels in the (x, y) ranges of an RGB8 image of width `w` whose channels are not all
/// equal (a colour, not white, grey or black) and that `keep` accepts.
pub fn chromatic(
    px: &[u8],
    w: usize,
    (xs, ys): (std::ops::Range<usize>, std::ops::Range<usize>),
    keep: impl Fn([u8; 3]) -> bool,
) -> usize {
    ys.flat_map(|y| xs.clone().map(move |x| 3 * (y * w + x)))
        .map(|i| [px[i], px[i + 1], px[i + 2]])
        .filter(|p| !(p[0] == p[1] && p[1] == p[2]) && keep(*p))
        .count()
}

/// A costs file of the import domain's `long` format (CSV): `envs` environments of `l`
/// elements each, split train, train, validation, test in turn, `cost(e, j)` as written.
pub fn long_costs(envs: usize, l: usize, cost: impl Fn(usize, usize) -> String) -> String {
    let mut out = String::from("env_id,element_id,cost,split\n");
    for e in 0..envs {
        let split = ["train", "train", "validation", "test"][e % 4];
        for j in 0..l {
            out += &format!("{e},{j},{},{split}\n", cost(e, j));
        }
    }
    out
}

/// A config of the import domain over `long` files `costs` and `features`, with `rest`
/// (more sections, each line ending in a newline) after the sample section.
pub fn import_config(costs: &str, features: &str, rest: &str) -> String {
    format!(
        "domain: import\nsample:\n  format: long\n  costs: {costs}\n  features: {features}\n{rest}"
    )
}

impl Project {
    /// An import project's `long` files, each `(path, text)` (costs, then features), and
    /// `config` over them ([`import_config`] with `rest`).
    pub fn write_import(&self, config: &str, files: [(&str, &str); 2], rest: &str) {
        let [(costs, costs_text), (features, features_text)] = files;
        self.write(costs, costs_text);
        self.write(features, features_text);
        self.write(config, &import_config(costs, features, rest));
    }
}
