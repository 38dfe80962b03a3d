//! What a stage sees: the step context (time, units, active set) and the mutable state.

use crate::config::{Boundary, Config};
use crate::integrate::timeline::Timeline;
use crate::math::Vec3;
use crate::particles::Particles;
use crate::tree::Tree;
use crate::units::Units;
use rayon::prelude::*;

/// The evolving physical state.
#[derive(Debug, Clone)]
pub struct State {
    /// All local particles.
    pub particles: Particles,
    /// Boundary conditions.
    pub boundary: Boundary,
    /// Sides of a periodic box [internal length] (zero when isolated).
    pub period: Vec3,
    /// The octree over all particles, built or refreshed by the tree stage (empty without one).
    pub tree: Tree,
    /// Inactive particles whose step the timestep limiter shortened at this step, with the
    /// move of their step's midpoint [ticks] (negative); filled during `limit_bins`, so later
    /// stages can shift their own half-kicked quantities the same way.
    pub woken: Vec<(usize, f64)>,
    /// Velocities of the gas particles predicted to the current tick from the accelerations of
    /// their last force computation, taken before the active particles' accelerations are
    /// zeroed for the new one (`predict_velocities`); the SPH stages and kicks of this step
    /// read them.
    pub vel_pred: Vec<Vec3>,
    /// True when `vel_pred` holds every gas particle; otherwise only the active gas's entries
    /// (and those a stage refreshed with `predict_velocities_of`) are current, and readers
    /// predict the others themselves (`predicted_velocity`: their accelerations are intact).
    pub vel_pred_complete: bool,
}

impl State {
    /// State of `particles` with no tree yet.
    pub fn new(particles: Particles, boundary: Boundary, period: Vec3) -> Self {
        Self {
            particles,
            boundary,
            period,
            tree: Tree::default(),
            woken: vec![],
            vel_pred: vec![],
            vel_pred_complete: false,
        }
    }

    /// Fill `vel_pred` for tick `ti`: v_half + a (t - t_mid) with each gas particle's last
    /// acceleration. Call it before zeroing the accelerations of the active particles.
    pub fn predict_velocities(&mut self, ti: u64, tl: &crate::integrate::timeline::Timeline) {
        use rayon::prelude::*;
        let p = &self.particles;
        self.vel_pred.resize(p.n_gas, Vec3::zeros());
        self.vel_pred
            .par_iter_mut()
            .enumerate()
            .with_min_len(crate::math::PAR_MIN_LEN)
            .for_each(|(i, v)| *v = crate::integrate::kick_drift::predicted_velocity(p, i, ti, tl));
        self.vel_pred_complete = true;
    }

    /// `predict_velocities` for the `active` gas alone when it is a small share of the gas
    /// (the other entries are then stale: see `vel_pred_complete`), for all gas otherwise.
    pub fn predict_active_velocities(
        &mut self,
        active: &ActiveSet,
        ti: u64,
        tl: &crate::integrate::timeline::Timeline,
    ) {
        let n_gas = self.particles.n_gas;
        if !active.is_few_of(n_gas) {
            return self.predict_velocities(ti, tl);
        }
        self.vel_pred.resize(n_gas, Vec3::zeros());
        for &i in active.below(n_gas) {
            self.vel_pred[i] = crate::integrate::kick_drift::predicted_velocity(&self.particles, i, ti, tl);
        }
        self.vel_pred_complete = false;
    }

    /// Bring the `vel_pred` entries of the gas particles `list` that `active` does not mark
    /// to tick `ti` (after `predict_active_velocities`; the active ones are current already and
    /// their accelerations are zeroed).
    pub fn predict_velocities_of(
        &mut self,
        list: impl Iterator<Item = usize>,
        active: &ActiveSet,
        ti: u64,
        tl: &crate::integrate::timeline::Timeline,
    ) {
        for j in list.filter(|&j| !active.mask[j]) {
            self.vel_pred[j] = crate::integrate::kick_drift::predicted_velocity(&self.particles, j, ti, tl);
        }
    }

    /// Re-sort the particles (new index k holds old particle `perm[k]`), keeping the tree's
    /// references valid.
    pub fn permute(&mut self, perm: &[usize]) {
        self.particles.permute(perm);
        self.tree.remap(perm);
        // a per-step value, predicted again before the next force computation
        self.vel_pred.clear();
        self.vel_pred_complete = false;
    }

    /// Nearest-image separation `a - b` under the boundary conditions.
    pub fn separation(&self, a: &Vec3, b: &Vec3) -> Vec3 {
        crate::tree::neighbours::separation(*a, *b, self.periodic())
    }

    /// The box sides when periodic, for the neighbour search.
    pub fn periodic(&self) -> Option<Vec3> {
        (self.boundary == Boundary::Periodic).then_some(self.period)
    }
}

/// The particles that get new forces this step.
#[derive(Debug, Clone, Default)]
pub struct ActiveSet {
    /// Indices of active particles, increasing.
    pub list: Vec<usize>,
    /// `mask[i]` is true when particle i is active.
    pub mask: Vec<bool>,
}

/// Below this share of active particles the helpers loop over the active list alone (one
/// thread: a few thousand cheap updates cost less than waking the pool), above it over every
/// particle in parallel with the mask.
const SPARSE_SHARE: usize = 8;

impl ActiveSet {
    /// Every one of `n` particles active.
    pub fn all(n: usize) -> Self {
        Self { list: (0..n).collect(), mask: vec![true; n] }
    }

    /// The active particles with indices below `n` (the active gas for n = n_gas).
    pub fn below(&self, n: usize) -> &[usize] {
        &self.list[..self.list.partition_point(|&i| i < n)]
    }

    /// True when the active particles below `n` are fewer than one in `SPARSE_SHARE` of them:
    /// the test by which the velocity predictions and the SPH force loop choose to work on the
    /// active particles and their neighbours alone.
    pub fn is_few_of(&self, n: usize) -> bool {
        SPARSE_SHARE * self.below(n).len() < n
    }

    /// Number of active particles.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// True when nothing is active.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// Make `list` (increasing, no repeats) the active set of `n` particles, updating the
    /// mask in O(old + new active) rather than O(n).
    pub fn set(&mut self, n: usize, list: Vec<usize>) {
        if self.mask.len() != n {
            self.mask.clear();
            self.mask.resize(n, false);
        } else {
            for &i in &self.list {
                self.mask[i] = false;
            }
        }
        for &i in &list {
            self.mask[i] = true;
        }
        self.list = list;
    }

    /// Follow a re-sort of the particles (new index k holds old particle `perm[k]`).
    pub fn remap(&mut self, perm: &[usize]) {
        let new_index = crate::particles::new_indices(perm);
        let mut list: Vec<usize> = self.list.iter().map(|&i| new_index[i]).collect();
        list.sort_unstable();
        self.mask.clear(); // the old mask is in the old order: `set` starts a fresh one
        self.set(perm.len(), list);
    }

    fn sparse(&self, n: usize) -> bool {
        SPARSE_SHARE * self.list.len() < n
    }

    /// `f(i, &mut a[i])` for every active particle i below `a.len()`.
    pub fn for_each_mut<A: Send>(&self, a: &mut [A], f: impl Fn(usize, &mut A) + Sync + Send) {
        if self.sparse(a.len()) {
            let n = a.len();
            for &i in self.list.iter().take_while(|&&i| i < n) {
                f(i, &mut a[i]);
            }
        } else {
            let mask = &self.mask;
            a.par_iter_mut()
                .enumerate()
                .with_min_len(crate::math::PAR_MIN_LEN)
                .filter(|(i, _)| mask[*i])
                .for_each(|(i, x)| f(i, x));
        }
    }

    /// `f(i, &mut a[i], &mut b[i])` for every active particle i below `a.len()` (= `b.len()`).
    pub fn for_each_mut2<A: Send, B: Send>(
        &self,
        a: &mut [A],
        b: &mut [B],
        f: impl Fn(usize, &mut A, &mut B) + Sync + Send,
    ) {
        debug_assert_eq!(a.len(), b.len());
        if self.sparse(a.len()) {
            let n = a.len();
            for &i in self.list.iter().take_while(|&&i| i < n) {
                f(i, &mut a[i], &mut b[i]);
            }
        } else {
            let mask = &self.mask;
            a.par_iter_mut()
                .zip(b.par_iter_mut())
                .enumerate()
                .with_min_len(crate::math::PAR_MIN_LEN)
                .filter(|(i, _)| mask[*i])
                .for_each(|(i, (x, y))| f(i, x, y));
        }
    }
}

/// The particles of each time bin, so that a step finds its active particles in
/// O(active) instead of scanning every particle's bin.
///
/// Every particle of bin b ends its step at the ticks divisible by 2^b, so the active set of
/// tick ti is the union of the lists of bins 0..=trailing_zeros(ti), which `take_active`
/// drains; the active particles are pushed back under their new bins once those are known.
/// A particle whose bin changes while it is inactive (a limiter wake-up) is pushed under its
/// new bin and leaves a stale entry under the old one, recognised (its bin differs from the
/// list's) and dropped when that list is read.
#[derive(Debug, Clone, Default)]
pub struct BinLists {
    lists: Vec<Vec<u32>>,
}

impl BinLists {
    /// Lists of the particles with bins `bins`.
    pub fn new(bins: &[u8]) -> Self {
        let mut s = Self::default();
        s.rebuild(bins);
        s
    }

    /// Refill every list from `bins` (after a re-sort or a restart).
    pub fn rebuild(&mut self, bins: &[u8]) {
        self.lists.iter_mut().for_each(|l| l.clear());
        for (i, &b) in bins.iter().enumerate() {
            self.push(i, b);
        }
    }

    /// File particle `i` under bin `b`.
    pub fn push(&mut self, i: usize, b: u8) {
        let b = b as usize;
        if self.lists.len() <= b {
            self.lists.resize_with(b + 1, Vec::new);
        }
        self.lists[b].push(i as u32);
    }

    /// Smallest bin holding a particle (stale entries at the ends of lists are dropped on the
    /// way); None when empty.
    pub fn smallest_bin(&mut self, bins: &[u8]) -> Option<u8> {
        for (b, list) in self.lists.iter_mut().enumerate() {
            while let Some(&i) = list.last() {
                if bins[i as usize] as usize == b {
                    return Some(b as u8);
                }
                list.pop();
            }
        }
        None
    }

    /// Remove and return, increasing and without repeats, the particles of bins `0..=level`
    /// (those active at a tick with `level` trailing zero bits).
    pub fn take_active(&mut self, level: u32, bins: &[u8]) -> Vec<usize> {
        let mut out = Vec::new();
        for (b, list) in self.lists.iter_mut().enumerate().take(level as usize + 1) {
            out.extend(list.drain(..).filter(|&i| bins[i as usize] as usize == b).map(|i| i as usize));
        }
        out.par_sort_unstable();
        out.dedup();
        out
    }
}

/// Read-only context of one force computation.
pub struct StepCtx<'a> {
    /// Current time [internal time].
    pub time: f64,
    /// Current integer time.
    pub ti_current: u64,
    /// Internal units.
    pub units: &'a Units,
    /// The run configuration.
    pub config: &'a Config,
    /// Which particles are active.
    pub active: &'a ActiveSet,
    /// The integer timeline (bin lengths).
    pub timeline: &'a Timeline,
}

/// Timestep votes: each active particle's smallest requested step and who asked for it,
/// indexed by position in the active list (so that a step with few active particles costs
/// little, however many particles there are).
#[derive(Debug, Clone, Default)]
pub struct DtVotes {
    /// Smallest requested timestep of the k-th active particle [internal time].
    pub dt: Vec<f64>,
    /// Index into `names` of the criterion that set `dt` (one byte per active particle).
    pub reason: Vec<u8>,
    /// Names of the criteria that voted; entry 0 is "dt_max".
    pub names: Vec<&'static str>,
}

impl DtVotes {
    /// Votes for `n_active` particles, all starting at `dt_max` with reason "dt_max".
    pub fn reset(&mut self, n_active: usize, dt_max: f64) {
        self.dt.clear();
        self.dt.resize(n_active, dt_max);
        self.reason.clear();
        self.reason.resize(n_active, 0);
        self.names.clear();
        self.names.push("dt_max");
    }

    /// Name of the criterion that set the k-th active particle's vote.
    pub fn reason_of(&self, k: usize) -> &'static str {
        self.names[self.reason[k] as usize]
    }

    /// Lower the vote of every active particle i (the entries of `active`, the list the votes
    /// were reset for) to `f(i)` where that is smaller.
    pub fn vote_each(&mut self, active: &[usize], reason: &'static str, f: impl Fn(usize) -> f64 + Sync) {
        let code = match self.names.iter().position(|&n| n == reason) {
            Some(k) => k as u8,
            None => {
                self.names.push(reason);
                (self.names.len() - 1) as u8
            }
        };
        self.dt
            .par_iter_mut()
            .zip(self.reason.par_iter_mut())
            .zip(active.par_iter())
            .with_min_len(crate::math::PAR_MIN_LEN)
            .for_each(|((dt, r), &i)| {
                let v = f(i);
                if v < *dt {
                    *dt = v;
                    *r = code;
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::timeline::Timeline;

    /// The slow exact twin of `BinLists::take_active`: every particle whose bin's step divides
    /// the tick.
    fn scan(bins: &[u8], ti: u64) -> Vec<usize> {
        (0..bins.len()).filter(|&i| ti % Timeline::ticks_of_bin(bins[i]) == 0).collect()
    }

    /// The list loop (few active) and the masked parallel loop (many) update the same entries.
    #[test]
    fn active_loops_touch_exactly_the_active_particles() {
        let n = 10_000;
        for stride in [3usize, 97] {
            let mut set = ActiveSet::default();
            set.set(n, (0..n).step_by(stride).collect());
            let (mut a, mut b) = (vec![0.0f64; n], vec![0u32; n]);
            set.for_each_mut(&mut a, |i, x| *x = i as f64 + 0.5);
            set.for_each_mut2(&mut a, &mut b, |i, x, y| {
                *x *= 2.0;
                *y = i as u32;
            });
            for i in 0..n {
                let on = i % stride == 0;
                assert_eq!(a[i], if on { 2.0 * (i as f64 + 0.5) } else { 0.0 }, "stride {stride}");
                assert_eq!(b[i], if on { i as u32 } else { 0 });
            }
        }
    }

    /// Over many steps with bins changing at every step and wake-ups of inactive particles, the
    /// lists give the active set the scan gives, and the mask follows the list.
    #[test]
    fn bin_lists_find_what_a_scan_finds() {
        let n = 500;
        let mut state = 12345u64;
        let mut rand = move |m: u64| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) % m
        };
        let mut bins: Vec<u8> = (0..n).map(|_| 3 + rand(5) as u8).collect();
        let mut lists = BinLists::new(&bins);
        let mut active = ActiveSet::all(n);
        let mut ti = 0u64;
        for _ in 0..400 {
            let b_min = lists.smallest_bin(&bins).unwrap();
            assert_eq!(b_min, *bins.iter().min().unwrap());
            ti = Timeline::next_sync(ti, b_min);
            let list = lists.take_active(ti.trailing_zeros(), &bins);
            assert_eq!(list, scan(&bins, ti), "tick {ti}");
            active.set(n, list);
            assert_eq!(active.mask.iter().filter(|&&m| m).count(), active.len());
            // new bins for the active particles (larger ones only where the tick allows)
            for &i in &active.list {
                let mut b = 1 + rand(7) as u8;
                while ti % Timeline::ticks_of_bin(b) != 0 {
                    b -= 1;
                }
                bins[i] = b;
                lists.push(i, b);
            }
            // a wake-up: an inactive particle moved to a smaller bin that ends at a later tick
            let j = rand(n as u64) as usize;
            if !active.mask[j] && bins[j] > 1 {
                bins[j] -= 1;
                lists.push(j, bins[j]);
            }
        }
    }
}
