//! Checkpoints: the complete state of a run in one HDF5 file per rank, so that a restarted
//! run continues bit for bit as if it had never stopped.
//!
//! One rank writes `output.dir/restart.hdf5`; P MPI ranks write the set `restart.0.hdf5` ...
//! `restart.{P-1}.hdf5`, each file with its rank's particles, its stages' data and the
//! decomposition. Every file is written under a temporary name and renamed once every rank has
//! written its own (`write_unpublished`, `publish`), so the previous checkpoint survives a
//! crash during writing. A set is read back on any number of ranks (`read_for_ranks`): on the
//! same number each rank reads its own file and the run continues bit for bit; on another
//! number each rank reads every file k with k mod (ranks) = rank, keeps the particles and the
//! stages' per-particle arrays, and the run decomposes them anew and rebuilds its trees.

use crate::config::Config;
use crate::error::{Result, SimError};
use crate::integrate::clock::Clock;
use crate::io::frame::OutputFrame;
use crate::io::h5;
use crate::io::ics::open_hdf5;
use crate::math::Vec3;
use crate::parallel::domain::Decomposition;
use crate::particles::gas::SPH_ARRAY_NAMES;
use crate::particles::{Common, Gas, Particles, N_TYPES};
use crate::pipeline::{Per, StageArrays, TravellingName};
use hdf5::{File, Group};
use std::path::{Path, PathBuf};

/// The checkpoint of a one-rank run in `dir`.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join("restart.hdf5")
}

/// The checkpoint file of `rank` in a run on `ranks` ranks in `dir`: `restart.hdf5` on one
/// rank, `restart.{rank}.hdf5` of a set on several.
pub fn path_of_rank(dir: &Path, rank: usize, ranks: usize) -> PathBuf {
    if ranks == 1 {
        path_in(dir)
    } else {
        dir.join(format!("restart.{rank}.hdf5"))
    }
}

/// The checkpoint `--restart` takes without a path: `restart.hdf5` or the set of
/// `restart.0.hdf5` in `dir`, whichever was written last (`restart.hdf5` when neither exists,
/// which the reader then reports as missing).
pub fn newest_in(dir: &Path) -> PathBuf {
    let (one, set) = (path_in(dir), path_of_rank(dir, 0, 2));
    let written = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match (written(&one), written(&set)) {
        (Some(a), Some(b)) if b > a => set,
        (None, Some(_)) => set,
        _ => one,
    }
}

/// Where a checkpoint file sits in a set written by several ranks.
#[derive(Debug, Clone, Copy)]
pub struct SetPart<'a> {
    /// The writing rank.
    pub rank: usize,
    /// Ranks of the run (files of the set).
    pub ranks: usize,
    /// The decomposition the particles were last moved by.
    pub decomposition: Option<&'a Decomposition>,
    /// Force computations since the last look for particles that left their segments.
    pub work_since_migration: u64,
}

/// What a checkpoint holds, borrowed from the running simulation.
pub struct CheckpointRef<'a> {
    pub config: &'a Config,
    pub particles: &'a Particles,
    pub period: Vec3,
    pub frame: OutputFrame,
    pub clock: Clock,
    pub diagnostics_len: u64,
    pub stages: Vec<(&'static str, StageArrays)>,
    /// On several ranks, this file's place in the set.
    pub part: Option<SetPart<'a>>,
}

/// A checkpoint read back.
pub struct Checkpoint {
    pub config_toml: String,
    pub particles: Particles,
    pub period: Vec3,
    pub frame: OutputFrame,
    pub clock: Clock,
    pub diagnostics_len: u64,
    pub stages: Vec<(String, StageArrays)>,
    /// Files of the set that was written (1 for a one-rank checkpoint).
    pub set_ranks: usize,
    /// The decomposition of the writing run, when this rank's file was read as written.
    pub decomposition: Option<Decomposition>,
    /// The writing run's force computations since its last look for particles that left
    /// their segments (0 from a one-rank checkpoint).
    pub work_since_migration: u64,
    /// False when a set was read on another number of ranks than wrote it: then `stages`
    /// holds only the per-particle arrays, and the particles need a new decomposition.
    pub as_written: bool,
}

/// Write `ck` to `path` atomically.
pub fn write(path: &Path, ck: &CheckpointRef) -> Result<()> {
    let tmp = write_unpublished(path, ck)?;
    publish(&tmp, path)
}

/// Write `ck` under the temporary name of `path`, which `publish` then gives it (on several
/// ranks once every rank has written its file); returns the temporary name.
pub fn write_unpublished(path: &Path, ck: &CheckpointRef) -> Result<PathBuf> {
    let tmp = crate::io::snapshot::temp_name(path);
    if let Err(e) = write_file(&tmp, ck) {
        let _ = std::fs::remove_file(&tmp);
        return Err(SimError::output(path, e));
    }
    Ok(tmp)
}

/// Give the file `write_unpublished` wrote at `tmp` its name `path`.
pub fn publish(tmp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(tmp, path).map_err(|e| SimError::output(path, e))
}

fn write_file(tmp: &Path, ck: &CheckpointRef) -> hdf5::Result<()> {
    let f = File::with_options().with_fcpl(|p| p.obj_track_times(false)).create(tmp)?;
    let m = h5::group(&f, "Meta")?;
    h5::attr_str(&m, "config_toml", &ck.config.to_toml())?;
    h5::attr_u64s(
        &m,
        "clock",
        &[ck.clock.ti_current, ck.clock.step, ck.clock.next_output as u64, ck.clock.forces_computed as u64],
    )?;
    h5::attr_u64s(&m, "n_gas", &[ck.particles.n_gas as u64])?;
    let per_type: Vec<u64> = ck.particles.n_per_type().iter().map(|&n| n as u64).collect();
    h5::attr_u64s(&m, "n_per_type", &per_type)?;
    h5::attr_u64s(&m, "diagnostics_len", &[ck.diagnostics_len])?;
    let (b, s, l) = (ck.frame.box_size, ck.frame.shift, ck.period);
    h5::attr_f64s(&m, "frame", &[b.x, b.y, b.z, s.x, s.y, s.z, l.x, l.y, l.z])?;
    if let Some(part) = ck.part {
        h5::attr_u64s(&m, "set", &[part.rank as u64, part.ranks as u64])?;
        if let Some(d) = part.decomposition {
            h5::attr_f64s(&m, "decomposition_cube", &[d.lo.x, d.lo.y, d.lo.z, d.side])?;
            h5::attr_u64s(&m, "decomposition_splits", &d.splits)?;
        }
        h5::attr_u64s(&m, "work_since_migration", &[part.work_since_migration])?;
    }
    let p = h5::group(&f, "Particles")?;
    let a = &ck.particles.all;
    h5::dataset_vec3(&p, "pos", &a.pos, true)?;
    h5::dataset_vec3(&p, "vel", &a.vel, true)?;
    h5::dataset_vec3(&p, "acc", &a.acc, true)?;
    h5::dataset_f64(&p, "mass", &a.mass, true)?;
    h5::dataset_u64(&p, "id", &a.id)?;
    h5::dataset_f64(&p, "pot", &a.pot, true)?;
    let bins: Vec<u64> = a.time_bin.iter().map(|&b| b as u64).collect();
    h5::dataset_u64(&p, "time_bin", &bins)?;
    h5::dataset_u64(&p, "ti_begin", &a.ti_begin)?;
    let g = &ck.particles.gas;
    h5::dataset_f64(&p, "gas_u", &g.u, true)?;
    for (name, a) in SPH_ARRAY_NAMES.iter().zip(g.sph_arrays()) {
        h5::dataset_f64(&p, &format!("gas_{name}"), a, true)?;
    }
    let s = h5::group(&f, "Stages")?;
    for (name, arrays) in &ck.stages {
        let sg = h5::group(&s, name)?;
        for (k, v) in arrays {
            h5::dataset_f64(&sg, k, v, true)?;
        }
    }
    f.close()
}

/// Read a checkpoint.
pub fn read(path: &Path) -> Result<Checkpoint> {
    read_file(path, true)
}

/// A checkpoint file's /Meta, and with `whole` its particles and stages too (else both empty).
fn read_file(path: &Path, whole: bool) -> Result<Checkpoint> {
    let f = open_hdf5(path)?;
    let bad = |what: &str, e: hdf5::Error| SimError::input(path, format!("checkpoint {what}: {e}"));
    let m = f.group("Meta").map_err(|e| bad("/Meta", e))?;
    let config_toml = h5::read_attr_str(&m, "config_toml").map_err(|e| bad("Meta/config_toml", e))?;
    let u64s = |name: &str| m.attr(name).and_then(|a| a.read_raw::<u64>()).map_err(|e| bad(name, e));
    let clock = u64s("clock")?;
    let n_gas = u64s("n_gas")?;
    let dlen = u64s("diagnostics_len")?;
    let frame: Vec<f64> = m.attr("frame").and_then(|a| a.read_raw()).map_err(|e| bad("frame", e))?;
    if clock.len() != 4 || n_gas.len() != 1 || dlen.len() != 1 || frame.len() != 9 {
        return Err(SimError::input(path, "checkpoint /Meta attributes have the wrong length"));
    }
    // checkpoints before particle types 2-5 have n_gas alone: the rest is dark matter
    let per_type = match m.attr("n_per_type") {
        Ok(_) => {
            let v = u64s("n_per_type")?;
            let n: [u64; N_TYPES] =
                v.try_into().map_err(|_| SimError::input(path, "checkpoint Meta/n_per_type: expected 6 counts"))?;
            Some(n.map(|k| k as usize))
        }
        Err(_) => None,
    };
    let (particles, stages) = if whole {
        let p = f.group("Particles").map_err(|e| bad("/Particles", e))?;
        (read_particles(&p, path, n_gas[0] as usize, per_type)?, read_stages(&f, path)?)
    } else {
        (Particles::default(), Vec::new())
    };
    let (set_ranks, decomposition, work_since_migration) = read_set(&m, path)?;
    Ok(Checkpoint {
        config_toml,
        particles,
        period: Vec3::new(frame[6], frame[7], frame[8]),
        frame: OutputFrame {
            box_size: Vec3::new(frame[0], frame[1], frame[2]),
            shift: Vec3::new(frame[3], frame[4], frame[5]),
        },
        clock: Clock {
            ti_current: clock[0],
            step: clock[1],
            next_output: clock[2] as usize,
            forces_computed: clock[3] != 0,
        },
        diagnostics_len: dlen[0],
        stages,
        set_ranks,
        decomposition,
        work_since_migration,
        as_written: true,
    })
}

/// The number of files of the set a checkpoint's /Meta belongs to (1 without `set`), the
/// decomposition it holds and the work since the last look for particles that left their
/// segments (0 where not written).
fn read_set(m: &Group, path: &Path) -> Result<(usize, Option<Decomposition>, u64)> {
    let bad = |what: &str, e: hdf5::Error| SimError::input(path, format!("checkpoint Meta/{what}: {e}"));
    let names = m.attr_names().map_err(|e| bad("attributes", e))?;
    if !names.iter().any(|n| n == "set") {
        return Ok((1, None, 0));
    }
    let work: Vec<u64> = if names.iter().any(|n| n == "work_since_migration") {
        m.attr("work_since_migration").and_then(|a| a.read_raw()).map_err(|e| bad("work_since_migration", e))?
    } else {
        vec![0]
    };
    let set: Vec<u64> = m.attr("set").and_then(|a| a.read_raw()).map_err(|e| bad("set", e))?;
    let [rank, ranks] = set[..] else {
        return Err(SimError::input(path, "checkpoint Meta/set: expected (rank, ranks)"));
    };
    if ranks == 0 || rank >= ranks {
        return Err(SimError::input(path, format!("checkpoint Meta/set: rank {rank} of {ranks} ranks")));
    }
    let decomposition = match m.attr("decomposition_splits") {
        Err(_) => None,
        Ok(a) => {
            let splits: Vec<u64> = a.read_raw().map_err(|e| bad("decomposition_splits", e))?;
            let cube: Vec<f64> =
                m.attr("decomposition_cube").and_then(|a| a.read_raw()).map_err(|e| bad("decomposition_cube", e))?;
            if cube.len() != 4 || splits.len() != ranks as usize + 1 {
                return Err(SimError::input(
                    path,
                    format!("checkpoint Meta/decomposition: expected a cube of 4 values and {} splits", ranks + 1),
                ));
            }
            Some(Decomposition { lo: Vec3::new(cube[0], cube[1], cube[2]), side: cube[3], splits })
        }
    };
    Ok((ranks as usize, decomposition, work.first().copied().unwrap_or(0)))
}

/// The checkpoint of `rank` of `ranks` from the checkpoint or set `path` (any file of a set):
/// its own file when the set was written by as many ranks, else the particles of every file k
/// with k mod `ranks` = `rank` (none when there are fewer files than ranks) with the stages'
/// arrays named in `per_particle` concatenated along, type by type as the particles are
/// (`as_written` false). Every file must hold the same step.
pub fn read_for_ranks(path: &Path, rank: usize, ranks: usize, per_particle: &[TravellingName]) -> Result<Checkpoint> {
    // the given file's /Meta alone: its particles are read only by the rank they fall to
    let mut ck = read_file(path, false)?;
    let files = match ck.set_ranks {
        1 => vec![path.to_path_buf()],
        n => crate::io::ics::multi_file_parts(path, n)?,
    };
    if ck.set_ranks == ranks {
        let own = read(&files[rank])?;
        same_point(&ck, &own, &files[rank])?;
        return Ok(own);
    }
    ck.as_written = false;
    ck.decomposition = None;
    for (_, file) in files.iter().enumerate().filter(|(k, _)| k % ranks == rank) {
        let part = read(file)?;
        same_point(&ck, &part, file)?;
        ck = merged(ck, part, per_particle, file)?;
    }
    for (stage, arrays) in &ck.stages {
        for (name, v) in arrays {
            let (n, what) = indexed_like(per_particle, stage, name, &ck.particles);
            if v.len() != n {
                return Err(SimError::input(
                    path,
                    format!("checkpoint set: /Stages/{stage}/{name} holds {} values for {n} {what}", v.len()),
                ));
            }
        }
    }
    Ok(ck)
}

/// How many values the travelling array `stage`/`name` holds for `p`, and of what.
fn indexed_like(names: &[TravellingName], stage: &str, name: &str, p: &Particles) -> (usize, &'static str) {
    match names.iter().find(|(s, n, _)| *s == stage && *n == name) {
        Some((_, _, Per::Gas)) => (p.n_gas, "gas particles"),
        _ => (p.len(), "particles"),
    }
}

/// An error unless `part` (read from `file`) was written at the same step as `first`.
fn same_point(first: &Checkpoint, part: &Checkpoint, file: &Path) -> Result<()> {
    if (part.clock.step, part.clock.ti_current, part.set_ranks)
        != (first.clock.step, first.clock.ti_current, first.set_ranks)
    {
        return Err(SimError::input(
            file,
            format!(
                "checkpoint set is mixed: this file is at step {} of a {}-file set, the file given at step {} of a {}-file set",
                part.clock.step, part.set_ranks, first.clock.step, first.set_ranks
            ),
        ));
    }
    Ok(())
}

/// `acc` with the particles of `part` appended type by type, and the per-particle arrays of
/// its stages with them.
fn merged(mut acc: Checkpoint, part: Checkpoint, per_particle: &[TravellingName], file: &Path) -> Result<Checkpoint> {
    let (ra, rb) = (acc.particles.type_ranges(), part.particles.type_ranges());
    let na = acc.particles.len();
    for (stage, arrays) in part.stages {
        let kept = |n: &str| per_particle.iter().any(|(s, k, _)| *s == stage.as_str() && *k == n);
        for (name, v) in arrays.into_iter().filter(|(n, _)| kept(n)) {
            let (nb, what) = indexed_like(per_particle, &stage, &name, &part.particles);
            if v.len() != nb {
                return Err(SimError::input(
                    file,
                    format!("checkpoint /Stages/{stage}/{name}: {} values for {nb} {what}", v.len()),
                ));
            }
            // a per-gas array joins the gas (type 0) alone
            let types = if nb == part.particles.len() { ra.len() } else { 1 };
            let slot = match acc.stages.iter().position(|(s, _)| *s == stage) {
                Some(k) => k,
                None => {
                    acc.stages.push((stage.clone(), Vec::new()));
                    acc.stages.len() - 1
                }
            };
            let list = &mut acc.stages[slot].1;
            let old = match list.iter().position(|(n, _)| *n == name) {
                Some(k) => list.swap_remove(k).1,
                None if na == 0 => Vec::new(),
                None => {
                    return Err(SimError::input(
                        file,
                        format!("checkpoint /Stages/{stage}/{name}: missing in an earlier file of the set"),
                    ));
                }
            };
            let mut joined = Vec::with_capacity(old.len() + nb);
            for (a, b) in ra.iter().zip(&rb).take(types) {
                joined.extend_from_slice(&old[a.clone()]);
                joined.extend_from_slice(&v[b.clone()]);
            }
            list.push((name, joined));
        }
    }
    acc.particles = acc.particles.concat(part.particles);
    Ok(acc)
}

fn read_particles(p: &Group, path: &Path, n_gas: usize, per_type: Option<[usize; N_TYPES]>) -> Result<Particles> {
    let bad = |what: &str, e: hdf5::Error| SimError::input(path, format!("checkpoint /Particles/{what}: {e}"));
    let f64s = |name: &str| p.dataset(name).and_then(|d| d.read_raw::<f64>()).map_err(|e| bad(name, e));
    let u64s = |name: &str| p.dataset(name).and_then(|d| d.read_raw::<u64>()).map_err(|e| bad(name, e));
    let vec3 = |name: &str| -> Result<Vec<Vec3>> {
        Ok(f64s(name)?.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect())
    };
    let all = Common {
        pos: vec3("pos")?,
        vel: vec3("vel")?,
        acc: vec3("acc")?,
        mass: f64s("mass")?,
        id: u64s("id")?,
        pot: f64s("pot")?,
        time_bin: u64s("time_bin")?.into_iter().map(|b| b as u8).collect(),
        ti_begin: u64s("ti_begin")?,
    };
    let mut gas = Gas { u: f64s("gas_u")?, ..Gas::default() };
    for (name, a) in SPH_ARRAY_NAMES.iter().zip(gas.sph_arrays_mut()) {
        let key = format!("gas_{name}");
        // checkpoints written before the ideal shapes existed resume without them (zeros:
        // none yet, the next density solve makes them)
        *a = if name.starts_with("shape_ideal") && !p.link_exists(&key) { vec![] } else { f64s(&key)? };
    }
    if gas.has_shapes() && gas.shape_ideal[0].is_empty() {
        gas.shape_ideal = std::array::from_fn(|_| vec![0.0; gas.shape_long.len()]);
    }
    let particles = match per_type {
        Some(n) if n[0] == n_gas => Particles::with_types(n, all, gas),
        Some(n) => {
            return Err(SimError::input(
                path,
                format!("checkpoint Meta/n_per_type {n:?} disagrees with n_gas = {n_gas}"),
            ));
        }
        None => Particles::new(n_gas, all, gas),
    };
    particles.check_lengths().map_err(|m| SimError::input(path, format!("checkpoint arrays inconsistent: {m}")))?;
    Ok(particles)
}

fn read_stages(f: &File, path: &Path) -> Result<Vec<(String, StageArrays)>> {
    let bad = |e: hdf5::Error| SimError::input(path, format!("checkpoint /Stages: {e}"));
    let s = f.group("Stages").map_err(bad)?;
    let mut out = Vec::new();
    for name in s.member_names().map_err(bad)? {
        let g = s.group(&name).map_err(bad)?;
        let mut arrays = Vec::new();
        for k in g.member_names().map_err(bad)? {
            let v: Vec<f64> = g.dataset(&k).and_then(|d| d.read_raw()).map_err(bad)?;
            arrays.push((k, v));
        }
        out.push((name, arrays));
    }
    Ok(out)
}

impl Checkpoint {
    /// A restart must keep the timeline, outputs, boundaries and the pipeline of the run that
    /// wrote the checkpoint; everything else (threads, logging, checkpoint interval) may change.
    pub fn check_compatible(&self, cfg: &Config, path: &Path) -> Result<()> {
        let old: Config = toml::from_str(&self.config_toml)
            .map_err(|e| SimError::input(path, format!("checkpoint configuration unreadable: {}", e.message())))?;
        let checks = [
            ("time", old.time == cfg.time),
            ("output.dir", old.output.dir == cfg.output.dir),
            (
                "output.interval/output.times",
                old.output.interval == cfg.output.interval && old.output.times == cfg.output.times,
            ),
            ("run.boundary", old.run.boundary == cfg.run.boundary),
            ("units", old.units == cfg.units),
            ("gravity", old.gravity == cfg.gravity),
            ("tree", old.tree == cfg.tree),
            ("hydro", old.hydro == cfg.hydro),
            ("external", old.external == cfg.external),
            ("timestep", old.timestep == cfg.timestep),
        ];
        for (what, same) in checks {
            if !same {
                return Err(SimError::input(path, format!("checkpoint was written with different `{what}` settings than the configuration now gives; restore them to restart")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A set written by two ranks read on one: each type's particles of file 0, then of file
    /// 1, with the travelling stage arrays following them (a per-gas one the gas alone) and
    /// the other arrays dropped; read on two, each rank gets its own file as written.
    #[test]
    fn a_set_read_on_fewer_ranks_is_joined_type_by_type() {
        let dir = tempfile::tempdir().unwrap();
        let config = Config::default();
        let dec = Decomposition { lo: Vec3::zeros(), side: 1.0, splits: vec![0, 7, crate::parallel::domain::KEY_END] };
        let counts = [[2, 3, 2, 0, 0, 0], [1, 1, 4, 0, 0, 0]];
        for (rank, n) in counts.iter().enumerate() {
            let total: usize = n.iter().sum();
            let mut all = Common::with_len(total);
            all.id = (0..total as u64).map(|k| 100 * rank as u64 + k).collect();
            let p = Particles::with_types(*n, all, Gas { u: vec![1.0; n[0]], ..Gas::default() });
            let ids: Vec<f64> = p.all.id.iter().map(|&i| i as f64).collect();
            let books = ids[..n[0]].to_vec();
            let ck = CheckpointRef {
                config: &config,
                particles: &p,
                period: Vec3::zeros(),
                frame: OutputFrame { box_size: Vec3::repeat(1.0), shift: Vec3::zeros() },
                clock: Clock { ti_current: 64, step: 3, next_output: 1, forces_computed: true },
                diagnostics_len: 10,
                stages: vec![(
                    "gravity",
                    vec![("acc_norm".into(), ids), ("books".into(), books), ("layout".into(), vec![1.0; 3])],
                )],
                part: Some(SetPart {
                    rank,
                    ranks: 2,
                    decomposition: Some(&dec),
                    work_since_migration: 17 + rank as u64,
                }),
            };
            write(&path_of_rank(dir.path(), rank, 2), &ck).unwrap();
        }
        let names = [("gravity", "acc_norm", Per::Particle), ("gravity", "books", Per::Gas)];
        let one = read_for_ranks(&path_of_rank(dir.path(), 1, 2), 0, 1, &names).unwrap();
        assert!(!one.as_written && one.decomposition.is_none());
        assert_eq!(one.particles.n_per_type(), [3, 4, 6, 0, 0, 0]);
        assert_eq!(one.particles.all.id, vec![0, 1, 100, 2, 3, 4, 101, 5, 6, 102, 103, 104, 105]);
        let kept = &one.stages[0].1;
        assert_eq!(kept.len(), 2, "only the travelling arrays");
        let ids: Vec<f64> = one.particles.all.id.iter().map(|&i| i as f64).collect();
        let array = |name: &str| &kept.iter().find(|(n, _)| n == name).unwrap().1;
        assert_eq!(array("acc_norm"), &ids);
        assert_eq!(array("books"), &ids[..3].to_vec());
        for (rank, n) in counts.iter().enumerate() {
            let own = read_for_ranks(&path_of_rank(dir.path(), 0, 2), rank, 2, &names).unwrap();
            assert!(own.as_written && own.decomposition.as_ref() == Some(&dec));
            assert_eq!(own.work_since_migration, 17 + rank as u64);
            assert_eq!(own.particles.n_per_type(), *n);
            assert_eq!(own.stages[0].1.len(), 3, "as written");
        }
        // three ranks: the third reads no file
        let third = read_for_ranks(&path_of_rank(dir.path(), 0, 2), 2, 3, &names).unwrap();
        assert!(third.particles.is_empty() && third.clock.step == 3);
    }
}
