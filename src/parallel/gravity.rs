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
    /// f64 values sent, headers included.
    pub values: u64,
    /// Target boxes of all ranks' domains, each gathered by every rank (`BOX_WIDTH` values).
    pub domain_boxes: u64,
}

impl ExchangeVolume {
    /// Bytes sent.
    pub fn bytes(&self) -> u64 {
        8 * self.values
    }
}

/// The essential trees of every other rank's tree for `mine`, this rank's target domain
/// (whose groups walk with `with_a_old`, or `without` where a target has no previous
/// acceleration), and the volume of the exchange (summed over every rank). Collective: every
/// rank calls it, with or without targets.
pub fn import_essential(
    comm: &Comm,
    tree: &Tree,
    mine: &TargetDomain,
    (with_a_old, without): (Opening, Opening),
    g: f64,
) -> Result<(Vec<Essential>, ExchangeVolume)> {
    let me = comm.rank();
    let published = mine.to_f64s();
    let domains = comm.all_gather_f64(&published);
    let mut send = Vec::with_capacity(comm.size());
    let mut sent = [0u64, 0, 0, (published.len() / BOX_WIDTH) as u64];
    for (r, d) in domains.iter().enumerate() {
        if r == me {
            send.push(Vec::new());
            continue;
        }
        let d = TargetDomain::from_f64s(d).ok_or_else(|| malformed("a target domain", r, d.len()))?;
        let e = tree.essential_for(&d, with_a_old, without, g);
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
    Ok((imports, ExchangeVolume { nodes: sent[0], particles: sent[1], values: sent[2], domain_boxes: sent[3] }))
}

fn malformed(what: &str, rank: usize, len: usize) -> SimError {
    let expected =
        if what == "a target domain" { format!(" (expected a multiple of {BOX_WIDTH})") } else { String::new() };
    SimError::Physics { stage: "mpi", msg: format!("{what} from rank {rank} is malformed: {len} values{expected}") }
}
