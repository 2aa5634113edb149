//! Progress reporting: indicatif bars on a terminal, plain periodic lines otherwise
//! (CI logs), nothing with `-q`.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use lp::pipeline::dag::Node;
use lp::pipeline::run::Observer;
use lp::progress::Progress;

#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Bars,
    Lines,
    Quiet,
}

pub struct Reporter {
    mode: Mode,
    multi: MultiProgress,
}

impl Reporter {
    pub fn new(quiet: bool) -> Reporter {
        let mode = if quiet {
            Mode::Quiet
        } else if std::io::stderr().is_terminal() {
            Mode::Bars
        } else {
            Mode::Lines
        };
        let multi = MultiProgress::with_draw_target(if mode == Mode::Bars {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        });
        Reporter { mode, multi }
    }

    fn line(&self, msg: &str) {
        match self.mode {
            Mode::Quiet => {}
            Mode::Bars => {
                let _ = self.multi.println(msg);
            }
            Mode::Lines => eprintln!("{msg}"),
        }
    }
}

/// The first 12 bytes of a key, as `lp status` shows it; the whole string when it is
/// shorter or does not split there (a key read from a hand-edited file).
pub(crate) fn short(key: &str) -> &str {
    key.get(..12).unwrap_or(key)
}

impl Observer for Reporter {
    fn started(&self, node: &Node) {
        self.line(&format!(
            "  run   {:<16} {}",
            node.instance,
            short(&node.key)
        ));
    }

    fn finished(&self, node: &Node, seconds: f64, rows: usize) {
        self.line(&format!(
            "  done  {:<16} {} {rows} rows in {seconds:.2}s",
            node.instance,
            short(&node.key)
        ));
    }

    fn computed_elsewhere(&self, node: &Node) {
        self.line(&format!(
            "  got   {:<16} {} (computed by another lp process)",
            node.instance,
            short(&node.key)
        ));
    }

    fn note(&self, node: &Node, message: &str) {
        self.line(&format!("  note  {:<16} {message}", node.instance));
    }

    fn waiting(&self, node: &Node) {
        self.line(&format!(
            "  wait  {:<16} another lp process is computing it",
            node.instance
        ));
    }

    fn warn(&self, message: &str) {
        // Warnings are shown even with -q: they report something that went wrong.
        if self.mode == Mode::Bars {
            let _ = self.multi.println(format!("warning: {message}"));
        } else {
            eprintln!("warning: {message}");
        }
    }

    fn progress<'a>(&'a self, node: &Node) -> Box<dyn Progress + 'a> {
        match self.mode {
            Mode::Quiet => Box::new(lp::progress::NoProgress),
            Mode::Bars => Box::new(Bar {
                name: node.instance.clone(),
                bar: Mutex::new(None),
                multi: &self.multi,
            }),
            Mode::Lines => Box::new(Lines {
                name: node.instance.clone(),
                total: AtomicU64::new(0),
                done: AtomicU64::new(0),
                start: Instant::now(),
                last: Mutex::new(Instant::now()),
            }),
        }
    }
}

/// A bar that appears only once its stage announces work (a stage that never
/// calls `set_total` shows no empty bar).
struct Bar<'a> {
    name: String,
    bar: Mutex<Option<ProgressBar>>,
    multi: &'a MultiProgress,
}

impl Progress for Bar<'_> {
    fn set_total(&self, total: u64) {
        let mut slot = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        match slot.as_ref() {
            Some(b) => b.set_length(total),
            None if total > 0 => {
                let bar = self.multi.add(ProgressBar::new(total));
                bar.set_style(
                    ProgressStyle::with_template(
                        "  {prefix:<16} [{bar:30}] {pos}/{len} {per_sec} eta {eta}",
                    )
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
                );
                bar.set_prefix(self.name.clone());
                *slot = Some(bar);
            }
            None => {}
        }
    }
    fn inc(&self, n: u64) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
            b.inc(n);
        }
    }
}

impl Drop for Bar<'_> {
    fn drop(&mut self) {
        if let Some(b) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
            b.finish_and_clear();
            self.multi.remove(&b);
        }
    }
}

/// Plain progress lines, at most one every 10 seconds per stage.
struct Lines {
    name: String,
    total: AtomicU64,
    done: AtomicU64,
    start: Instant,
    last: Mutex<Instant>,
}

impl Progress for Lines {
    fn set_total(&self, total: u64) {
        self.total.store(total, Ordering::Relaxed);
    }
    fn inc(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        let total = self.total.load(Ordering::Relaxed);
        let Ok(mut last) = self.last.try_lock() else {
            return;
        };
        if last.elapsed() < Duration::from_secs(10) {
            return;
        }
        *last = Instant::now();
        let secs = self.start.elapsed().as_secs_f64();
        let rate = done as f64 / secs.max(1e-9);
        let eta = if rate > 0.0 && total > done {
            format!(", eta {:.0}s", (total - done) as f64 / rate)
        } else {
            String::new()
        };
        eprintln!(
            "  ...   {:<16} {done}/{total} ({rate:.1}/s{eta})",
            self.name
        );
    }
}
