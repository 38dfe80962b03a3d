//! Conserved quantities and the run log: energies, momentum, angular momentum each step
//! (diagnostics.csv) and one log line per step (galforge.log, and the terminal).

use crate::error::{Result, SimError};
use crate::math::{det_sums, Vec3};
use crate::particles::Particles;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};

/// Global conserved quantities at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Conserved {
    /// Total mass [internal mass].
    pub mass: f64,
    /// Kinetic energy sum m v^2 / 2 [internal energy].
    pub e_kin: f64,
    /// Potential energy from the stages (self-gravity halved, external not) [internal energy].
    pub e_pot: f64,
    /// Thermal energy sum m u [internal energy].
    pub e_therm: f64,
    /// Energy radiated away so far [internal energy].
    pub e_rad: f64,
    /// Energy booked by the stages besides radiation (the Jeans floor's work) [internal energy].
    pub e_booked: f64,
    /// Total linear momentum.
    pub momentum: Vec3,
    /// Total angular momentum about the origin.
    pub ang_mom: Vec3,
}

impl Conserved {
    /// Kinetic + potential + thermal + radiated + booked (the Jeans floor's work).
    pub fn e_total(&self) -> f64 {
        self.e_kin + self.e_pot + self.e_therm + self.e_rad + self.e_booked
    }
}

/// Mass, kinetic and thermal energy, momentum and angular momentum of `p` with velocity
/// `vel(i)` of particle i (summed in a thread-independent order).
pub fn measure(p: &Particles, vel: impl Fn(usize) -> Vec3 + Sync) -> Conserved {
    let (pos, m) = (&p.all.pos, &p.all.mass);
    let s = det_sums::<9>(p.len(), |i| {
        let v = vel(i);
        let mv = v * m[i];
        let l = pos[i].cross(&mv);
        [m[i], 0.5 * m[i] * v.norm_squared(), mv.x, mv.y, mv.z, l.x, l.y, l.z, 0.0]
    });
    let u = &p.gas.u;
    let th = det_sums::<1>(p.n_gas, |i| [m[i] * u[i]]);
    Conserved {
        mass: s[0],
        e_kin: s[1],
        e_pot: 0.0,
        e_therm: th[0],
        e_rad: 0.0,
        e_booked: 0.0,
        momentum: Vec3::new(s[2], s[3], s[4]),
        ang_mom: Vec3::new(s[5], s[6], s[7]),
    }
}

/// Peak resident set size of this process [bytes] (VmHWM), 0 where /proc is missing.
pub fn peak_rss_bytes() -> u64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/status") else {
        return 0;
    };
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

/// Header of diagnostics.csv.
pub const CSV_HEADER: &str = "step,time,dt,n_active,synchronized,e_kin,e_pot,e_therm,e_rad,e_total,px,py,pz,lx,ly,lz";

/// The diagnostics CSV file, one row per step.
pub struct DiagnosticsFile {
    path: PathBuf,
    out: BufWriter<File>,
}

impl DiagnosticsFile {
    /// Create `path` afresh with its header: `CSV_HEADER` and the stages' `extra` columns.
    pub fn create(path: &Path, extra: &[&str]) -> Result<Self> {
        let f = File::create(path).map_err(|e| SimError::output(path, e))?;
        let mut d = Self { path: path.into(), out: BufWriter::new(f) };
        let tail: String = extra.iter().map(|c| format!(",{c}")).collect();
        writeln!(d.out, "{CSV_HEADER}{tail}").map_err(|e| SimError::output(path, e))?;
        Ok(d)
    }

    /// Reopen `path` for appending after truncating it to `len` bytes (the length recorded in
    /// a checkpoint), dropping rows written after that checkpoint.
    pub fn resume(path: &Path, len: u64) -> Result<Self> {
        let f = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| SimError::input(path, format!("cannot reopen diagnostics for the restart: {e}")))?;
        f.set_len(len).map_err(|e| SimError::output(path, e))?;
        let mut f = f;
        use std::io::Seek;
        f.seek(std::io::SeekFrom::End(0)).map_err(|e| SimError::output(path, e))?;
        Ok(Self { path: path.into(), out: BufWriter::new(f) })
    }

    /// Append one row.
    /// Append one row, `extra` the stages' columns.
    #[allow(clippy::too_many_arguments)]
    pub fn row(
        &mut self,
        step: u64,
        time: f64,
        dt: f64,
        n_active: usize,
        synced: bool,
        c: &Conserved,
        extra: &[f64],
    ) -> Result<()> {
        let tail: String = extra.iter().map(|v| format!(",{v:.17e}")).collect();
        write!(
            self.out,
            "{step},{time:.17e},{dt:.17e},{n_active},{},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{:.17e}",
            synced as u8,
            c.e_kin,
            c.e_pot,
            c.e_therm,
            c.e_rad,
            c.e_total(),
            c.momentum.x,
            c.momentum.y,
            c.momentum.z,
            c.ang_mom.x,
            c.ang_mom.y,
            c.ang_mom.z
        )
        .and_then(|_| writeln!(self.out, "{tail}"))
        .map_err(|e| SimError::output(&self.path, e))
    }

    /// Flush and return the file's length in bytes.
    pub fn flush_len(&mut self) -> Result<u64> {
        self.out.flush().map_err(|e| SimError::output(&self.path, e))?;
        let len = self.out.get_ref().metadata().map_err(|e| SimError::output(&self.path, e))?.len();
        Ok(len)
    }
}

/// The run log: every line to galforge.log; to the terminal every line under a progress bar,
/// or every `log_every`-th line when standard output is not a terminal.
pub struct Logger {
    file: BufWriter<File>,
    path: PathBuf,
    bar: Option<indicatif::ProgressBar>,
    log_every: u64,
}

impl Logger {
    /// Open `path` afresh, or append to it for a restart; show a progress bar of `total` ticks
    /// on a terminal.
    pub fn open(path: &Path, append: bool, log_every: u64, total: u64) -> Result<Self> {
        let f = OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(path)
            .map_err(|e| SimError::output(path, e))?;
        let bar = if std::io::stderr().is_terminal() {
            let b = indicatif::ProgressBar::new(total);
            let style = indicatif::ProgressStyle::with_template(
                "[{elapsed_precise}] {wide_bar} {percent:>3}% ETA {eta_precise} {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
            b.set_style(style);
            Some(b)
        } else {
            None
        };
        Ok(Self { file: BufWriter::new(f), path: path.into(), bar, log_every: log_every.max(1) })
    }

    /// A message that always reaches the terminal and the file (flushed, so that the file
    /// follows the run: lines are rare, one every `log_every` steps).
    pub fn info(&mut self, msg: &str) {
        let _ = writeln!(self.file, "{msg}").and_then(|_| self.file.flush());
        match &self.bar {
            Some(b) => b.println(msg),
            None => println!("{msg}"),
        }
    }

    /// True when `step_line` writes the line of this step.
    pub fn logs_step(&self, step: u64) -> bool {
        step % self.log_every == 0
    }

    /// The line of step `step` (made only when it is logged); `progress` is the current tick.
    pub fn step_line(&mut self, step: u64, progress: u64, line: impl FnOnce() -> String) {
        if let Some(b) = &self.bar {
            b.set_position(progress);
        }
        if !self.logs_step(step) {
            return;
        }
        let line = line();
        let _ = writeln!(self.file, "{line}").and_then(|_| self.file.flush());
        match &self.bar {
            Some(b) => b.set_message(format!("step {step}")),
            None => println!("{line}"),
        }
    }

    /// Flush the file and finish the bar.
    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
        if let Err(e) = self.file.flush() {
            eprintln!("warning: {}: {e}", self.path.display());
        }
    }
}
