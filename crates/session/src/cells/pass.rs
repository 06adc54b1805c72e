//! A fixed step's width refinement, in passes.
//!
//! One *pass* tests a worklist of leaves against the same snapshot of point
//! colours, in parallel, then applies the splits in cell-id order (tile by tile) and
//! traces the new points, all of a group at once. The next pass tests the children
//! and the leaves whose boundary the splits gave new points. The loop ends when a
//! pass splits nothing.
//!
//! The paper walks cells one by one and re-tests neighbours "in reverse order" so a
//! cell judged homogeneous is split after all if later points on its boundary say so.
//! Testing a pass on one snapshot makes the order irrelevant (and the result the same
//! whatever the thread count), and re-testing every touched leaf in the next pass
//! gives the same guarantee: when the loop ends, every eligible leaf was last tested
//! with all the points now on its boundary.
//!
//! A pass applies its verdicts and traces the new points in groups of at most
//! [`GROUP_SPLITS`] splits, and a caller may stop the step between two groups: the
//! pass, with its verdicts, is kept, and the next run applies the rest of them, so a
//! step stopped any number of times splits the same cells in the same order.
use super::{CellMode, Context, Ongoing, SplitVerdict};
use crate::control::{Flow, Progress};
use crescendo_refine::CellId;
use serde::{Deserialize, Serialize};

/// Splits a pass applies between two chances to stop, at most: some 130 000 new
/// points, a walk's batch ([`crate::walk`]), so that its tasks still fill the threads.
#[cfg(not(test))]
const GROUP_SPLITS: usize = 32768;
/// Few enough for the unit tests' small images to stop part-way through a pass.
#[cfg(test)]
const GROUP_SPLITS: usize = 16;

/// A fixed step's pass under way: its worklist, the verdicts on it (all from one
/// snapshot of the colours), how many of them are applied, and the next pass's
/// worklist so far.
#[derive(Serialize, Deserialize)]
pub(crate) struct Pass {
    work: Vec<CellId>,
    verdicts: Option<Vec<SplitVerdict>>,
    applied: usize,
    next: Vec<CellId>,
}

impl Pass {
    fn new(work: Vec<CellId>) -> Pass {
        Pass { work, verdicts: None, applied: 0, next: Vec::new() }
    }

    /// Whether its cells are cells of a lattice of `cells` cells.
    pub fn agrees(&self, cells: usize) -> bool {
        let fits = |ids: &[CellId]| ids.iter().all(|&id| (id as usize) < cells);
        fits(&self.work)
            && fits(&self.next)
            && self.verdicts.as_ref().is_none_or(|v| v.len() == self.work.len())
            && self.applied <= self.work.len()
    }
}

/// Where the group of verdicts from `from` ends: after `most` splits, or at the end.
fn group_end(verdicts: &[SplitVerdict], from: usize, most: usize) -> usize {
    if most == 0 {
        return from;
    }
    let mut splits = 0;
    for (k, v) in verdicts.iter().enumerate().skip(from) {
        splits += v.splits() as usize;
        if splits == most {
            return k + 1;
        }
    }
    verdicts.len()
}

/// How far a fixed step's width refinement has gone.
#[derive(Default, Serialize, Deserialize)]
pub(crate) enum Passes {
    /// Not started: the first pass tests every eligible leaf.
    #[default]
    Before,
    /// This pass is under way.
    Under(Pass),
    /// Finished, or ended at the memory limit.
    Done,
}

impl Passes {
    /// Whether a pass under way names cells of a lattice of `cells` cells.
    pub fn agrees(&self, cells: usize) -> bool {
        match self {
            Passes::Under(p) => p.agrees(cells),
            Passes::Before | Passes::Done => true,
        }
    }
}

impl CellMode {
    /// A fixed step's width refinement: splits cells until every one in the region is
    /// homogeneous (and passes the inclusion test) or as small as allowed, tracing
    /// the new points as it goes.
    pub(crate) fn refine(
        &mut self,
        cx: &mut Context,
        o: &mut Ongoing,
        after_batch: &mut dyn FnMut(&Progress) -> Flow,
    ) -> Flow {
        let scope = self.scope();
        let mut pass = match std::mem::take(&mut o.passes) {
            Passes::Before => Some(Pass::new(self.eligible_leaves(&scope))),
            Passes::Under(pass) => Some(pass),
            Passes::Done => None,
        };
        while let Some(mut p) = pass.take().filter(|p| !p.work.is_empty()) {
            if p.verdicts.is_none() {
                let (verdicts, _) =
                    self.memory.test(cx, &self.lattice, &p.work, &self.params, false, &mut o.refinement);
                p.verdicts = Some(verdicts);
            }
            let verdicts = p.verdicts.take().expect("just tested");
            while p.applied < p.work.len() {
                // No split past the memory limit: the step makes what fits, and ends.
                let limited = self.at_memory_limit(cx);
                let end = group_end(&verdicts, p.applied, if limited { 0 } else { GROUP_SPLITS });
                let group: Vec<(CellId, SplitVerdict)> = p.work[p.applied..end]
                    .iter()
                    .zip(&verdicts[p.applied..end])
                    .filter(|(_, v)| v.splits())
                    .map(|(&id, &v)| (id, v))
                    .collect();
                let applied = self.apply(cx.store, &group, &scope, cx.candidate_eye_rays, &mut o.refinement);
                p.applied = end;
                p.next.extend_from_slice(&applied.next);
                o.rays += self.trace_new(cx, &applied, &mut o.refinement);
                let flow = after_batch(&Progress { changed: applied.changed, rays: o.rays });
                if limited {
                    o.memory_limited = verdicts[end..].iter().any(|v| v.splits());
                    o.passes = Passes::Done;
                    return flow;
                }
                if flow == Flow::Stop {
                    p.verdicts = Some(verdicts);
                    o.passes = Passes::Under(p);
                    return Flow::Stop;
                }
            }
            // A touched leaf may have been split by a later group.
            let mut next = std::mem::take(&mut p.next);
            next.sort_unstable();
            next.dedup();
            next.retain(|&id| scope.eligible(&self.lattice, self.lattice.cell(id)));
            pass = Some(Pass::new(next));
        }
        o.passes = Passes::Done;
        Flow::Continue
    }
}
