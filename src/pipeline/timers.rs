//! Per-stage wall-clock timers, always on and cheap.

use std::time::Duration;

/// Accumulated wall-clock time per named part of the step.
#[derive(Debug, Clone, Default)]
pub struct Timers {
    entries: Vec<(&'static str, Duration, u64)>,
    /// Time of the current step per entry (reset each step).
    step: Vec<(&'static str, Duration)>,
}

impl Timers {
    /// Add `d` to timer `name`.
    pub fn add(&mut self, name: &'static str, d: Duration) {
        match self.entries.iter_mut().find(|e| e.0 == name) {
            Some(e) => {
                e.1 += d;
                e.2 += 1;
            }
            None => self.entries.push((name, d, 1)),
        }
        match self.step.iter_mut().find(|e| e.0 == name) {
            Some(e) => e.1 += d,
            None => self.step.push((name, d)),
        }
    }

    /// Time `f` under `name`.
    pub fn time<T>(&mut self, name: &'static str, f: impl FnOnce() -> T) -> T {
        let t0 = std::time::Instant::now();
        let r = f();
        self.add(name, t0.elapsed());
        r
    }

    /// "name=1.2ms ..." for the current step, then reset the step times.
    pub fn take_step_line(&mut self) -> String {
        let s =
            self.step.iter().map(|(n, d)| format!("{n}={:.3}ms", d.as_secs_f64() * 1e3)).collect::<Vec<_>>().join(" ");
        self.step.clear();
        s
    }

    /// Accumulated seconds per timer, in first-use order.
    pub fn totals(&self) -> Vec<(&'static str, f64)> {
        self.entries.iter().map(|e| (e.0, e.1.as_secs_f64())).collect()
    }

    /// Multi-line summary: total seconds, share and calls per timer.
    pub fn summary(&self) -> String {
        let total: f64 = self.entries.iter().map(|e| e.1.as_secs_f64()).sum();
        let mut lines = vec![format!("timers (total {:.3} s):", total)];
        for (n, d, c) in &self.entries {
            let s = d.as_secs_f64();
            let pct = if total > 0.0 { 100.0 * s / total } else { 0.0 };
            lines.push(format!("  {n:<14} {s:>10.3} s {pct:>5.1}% {c:>9} calls"));
        }
        lines.join("\n")
    }
}
