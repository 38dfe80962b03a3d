//! Gravity across ranks: each rank tells the others where its targets are, receives the
//! essential tree every other rank exports for that domain (`tree::essential`), and walks its
//! own tree and the imported ones into one interaction list per group of targets.

use super::comm::Comm;
use crate::error::{Result, SimError};
use crate::tree::essential::{Essential, TargetDomain, BOX_WIDTH};
use crate::tree::walk::Opening;
use crate::tree::Tree;

/// What one exchange of essential trees moved, summed over the ranks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ExchangeVolume {
    /// Nodes sent (terminal multipoles and the opened nodes above the particles).
    pub nodes: u64,
    /// Particles of opened leaves sent.
    pub particles: u64,
    /// f64 values of the essential trees sent, headers included.
    pub values: u64,
    /// Coarse target boxes published (`COARSE_BOXES` at most per rank), each gathered by
    /// every rank.
    pub domain_boxes: u64,
    /// Full target boxes sent, each to one rank that asked for them.
    pub fine_boxes: u64,
}

impl ExchangeVolume {
    /// Bytes of the essential trees sent.
    pub fn bytes(&self) -> u64 {
        8 * self.values
    }
}

/// Boxes at most of the coarse domain every rank publishes to all (the top levels of its box
/// hierarchy).
pub const COARSE_BOXES: usize = 64;

/// The essential trees of every other rank's tree for `mine`, this rank's target domain
/// (whose groups walk with `with_a_old`, or `without` where a target has no previous
/// acceleration), and the volume of the exchange (summed over every rank). Collective: every
/// rank calls it, with or without targets.
///
/// Every rank publishes its domain coarsened to at most `COARSE_BOXES` boxes
/// (`TargetDomain::coarse`), and every rank makes each other rank's essential tree for the
/// coarse domain. Where no coarse box rejects a leaf of more than one particle (a distant rank:
/// multipoles alone) it is sent as it is; otherwise the rank asks for the full boxes inside
/// each coarse box that rejected such a leaf, and makes the tree for the coarse
/// domain refined by them (`TargetDomain::refined`). Every version gives the receiving walks
/// the same interactions (a coarser domain only opens more nodes), so the forces are the same
/// bits whatever was refined, and a rank receives full boxes only where its tree's leaves
/// face another rank's targets: the boxes exchanged follow the domains' surfaces, not N.
pub fn import_essential(
    comm: &Comm,
    tree: &Tree,
    mine: &TargetDomain,
    openings: (Opening, Opening),
    g: f64,
) -> Result<(Vec<Essential>, ExchangeVolume)> {
    let me = comm.rank();
    let coarse = mine.coarse(COARSE_BOXES);
    let gathered = comm.all_gather_f64(&coarse.to_f64s());
    let mut domains = Vec::with_capacity(comm.size());
    for (r, d) in gathered.iter().enumerate() {
        domains.push(TargetDomain::from_f64s(d).ok_or_else(|| malformed("a target domain", r, d.len()))?);
    }
    let (exports, ask) = coarse_exports(tree, &domains, me, openings, g);
    let asked = comm.all_to_all_f64(ask);
    let (replies, fine_boxes) = refinement_replies(mine, coarse.boxes.len(), &asked);
    let fine = comm.all_to_all_f64(replies);
    let mut sent = [0u64, 0, 0, coarse.boxes.len() as u64, fine_boxes];
    let mut send = Vec::with_capacity(comm.size());
    for (r, e) in exports.into_iter().enumerate() {
        let e = match e {
            Some(e) => e,
            None => refined_export(tree, &domains[r], &fine[r], r, openings, g)?,
        };
        let v = if e.nodes.is_empty() { Vec::new() } else { e.to_f64s() };
        sent[0] += e.node_count() as u64;
        sent[1] += e.particle_count() as u64;
        sent[2] += v.len() as u64;
        send.push(v);
    }
    comm.sum_u64(&mut sent);
    let received = comm.all_to_all_f64(send);
    let mut imports = Vec::new();
    for (r, v) in received.iter().enumerate() {
        if r == me || v.is_empty() {
            continue;
        }
        imports.push(Essential::from_f64s(v).ok_or_else(|| malformed("an essential tree", r, v.len()))?);
    }
    let [nodes, particles, values, domain_boxes, fine_boxes] = sent;
    Ok((imports, ExchangeVolume { nodes, particles, values, domain_boxes, fine_boxes }))
}

/// Round 1: this tree's essential tree for every other rank's coarse domain where no coarse
/// box rejects a leaf of several particles (None where one does), and for each rank the
/// indices of the coarse boxes to ask it to refine (empty for none).
fn coarse_exports(
    tree: &Tree,
    domains: &[TargetDomain],
    me: usize,
    (with_a_old, without): (Opening, Opening),
    g: f64,
) -> (Vec<Option<Essential>>, Vec<Vec<f64>>) {
    let mut exports = Vec::with_capacity(domains.len());
    let mut ask = vec![Vec::new(); domains.len()];
    let mut rejecting = Vec::new();
    for (r, d) in domains.iter().enumerate() {
        if r == me {
            exports.push(Some(Essential::default()));
            continue;
        }
        let e = tree.essential_noting(d, with_a_old, without, g, Some(&mut rejecting));
        if rejecting.iter().any(|&x| x) {
            ask[r] = rejecting.iter().enumerate().filter(|(_, &x)| x).map(|(k, _)| k as f64).collect();
            exports.push(None);
        } else {
            exports.push(Some(e));
        }
    }
    (exports, ask)
}

/// Round 2: for each rank, the full boxes of `mine` inside the coarse boxes it asked about
/// (of `n_coarse`), as (coarse index, count, boxes) records, and the number of boxes sent.
fn refinement_replies(mine: &TargetDomain, n_coarse: usize, asked: &[Vec<f64>]) -> (Vec<Vec<f64>>, u64) {
    let mut sent = 0u64;
    let replies = asked
        .iter()
        .map(|ks| {
            let mut v = Vec::new();
            for &k in ks.iter().filter(|&&k| k >= 0.0 && (k as usize) < n_coarse) {
                let run = mine.run_of_coarse(COARSE_BOXES, k as usize);
                sent += run.len() as u64;
                v.extend_from_slice(&[k, run.len() as f64]);
                v.extend(TargetDomain { boxes: run.to_vec() }.to_f64s());
            }
            v
        })
        .collect();
    (replies, sent)
}

/// Round 3: the essential tree for rank `r`'s coarse domain `coarse` refined by its reply
/// `reply` (`refinement_replies`).
fn refined_export(
    tree: &Tree,
    coarse: &TargetDomain,
    reply: &[f64],
    r: usize,
    (with_a_old, without): (Opening, Opening),
    g: f64,
) -> Result<Essential> {
    let runs = fine_runs(reply).ok_or_else(|| malformed("a refined target domain", r, reply.len()))?;
    let mut runs = runs.into_iter().peekable();
    let refined = coarse.refined(|k| runs.next_if(|(at, _)| *at == k).map(|(_, boxes)| boxes));
    Ok(tree.essential_for(&refined, with_a_old, without, g))
}

/// The (coarse box index, full boxes) records of a refinement reply, in increasing index.
fn fine_runs(v: &[f64]) -> Option<Vec<(usize, Vec<crate::tree::essential::TargetBox>)>> {
    let mut out: Vec<(usize, Vec<_>)> = Vec::new();
    let mut at = 0;
    while at < v.len() {
        let (k, n) = (*v.get(at)? as usize, *v.get(at + 1)? as usize);
        let end = at + 2 + n * BOX_WIDTH;
        let boxes = TargetDomain::from_f64s(v.get(at + 2..end)?)?.boxes;
        if out.last().is_some_and(|(last, _)| *last >= k) {
            return None;
        }
        out.push((k, boxes));
        at = end;
    }
    Some(out)
}

fn malformed(what: &str, rank: usize, len: usize) -> SimError {
    let expected =
        if what == "a target domain" { format!(" (expected a multiple of {BOX_WIDTH})") } else { String::new() };
    SimError::Physics { stage: "mpi", msg: format!("{what} from rank {rank} is malformed: {len} values{expected}") }
}
