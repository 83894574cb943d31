//! The muscles over a whole cycle in one convex problem (`optimization.solve = cycle`):
//! the activations of every muscle at every frame, tied by first-order activation dynamics,
//! with the same equations of motion, reserves and costs as the frame-by-frame static
//! optimization ([`super::static_opt`]), solved by clarabel.
//!
//! Activation dynamics ȧ = (e − a)/τ, τ = τ_act while the excitation e exceeds a and τ_deact
//! otherwise (De Groote et al. 2016, Thelen 2003, constant time constants), with 0 ≤ e ≤ 1,
//! is convex in its *linear bounds* form: the rates a trajectory can have are exactly
//! −a/τ_deact ≤ ȧ ≤ (1 − a)/τ_act. Between frames k and k+1 (trapezoidal/midpoint rule,
//! ā the mean activation, ȧ = (a_{k+1} − a_k)/Δt) that is two linear inequalities per
//! muscle; the excitation of the interval follows exactly as e = ā + τ ȧ with τ chosen by
//! the sign of ȧ, and lies in [0, 1] by construction. On a stride (`periodic`) the last frame
//! leads into the frame one period after the first, so the cycle closes on itself.
//!
//! The EMG-informed mode adds, per EMG-mapped muscle and interval, w (e − s_c ε_c)², ε_c the
//! channel's normalised envelope and s_c ≥ 0 a per-channel scale that is a variable. For the
//! excitation to be linear, τ of each interval is fixed from the sign of ȧ of the previous
//! pass (the first from the envelope's own slope) and the problem re-solved, in place, until
//! the signs, the activations ([`ACTIVATION_SETTLED`]) or the cost ([`OBJECTIVE_SETTLED`])
//! settle (at most [`TRACKING_PASSES`]). The excitation cost (`cost_variable = excitation`)
//! is solved the same way, every rate first taken as rising.
//! Held-out channels keep their rows with a zero weight, so every leave-one-out run reuses
//! the one solver. Both legs are independent problems ([`components`]), solved side by side.
//!
//! The objective is the per-frame one summed over frames, so with time constants far below
//! the frame interval the solution is the static optimization's.
//!
//! Compliant tendons (`muscles.tendon = compliant`) keep every pass convex: each pass is a
//! whole-cycle solve with the tendons stretched by the previous pass's forces, the fixed
//! point of `static_opt::solve` (at most [`CYCLE_TENDON_PASSES`]).

use super::static_opt::{
    self, Cost, Csc, FrameInput, FrameProblem, SoFrame, SoSettings, SolverReport, finished_frame, frame_problem,
    sinmf_weight, unsolved_frame,
};
use crate::error::{Error, Result};
use crate::muscle::{MuscleGeometry, MuscleSettings};
use crate::settings::{CostVariable, CubicCone};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// Solves at most while the rate signs settle (excitation cost, EMG tracking): the
/// excitation cost on the Rajagopal stride settles in 6 (each sign re-read at most
/// [`FLIPS_BEFORE_FROZEN`] times), the EMG-informed mode in 2–3; a run that reaches the
/// limit unsettled warns.
pub const TRACKING_PASSES: usize = 12;

/// Sign changes of one interval's rate after which its sign is kept (see `update_signs`).
const FLIPS_BEFORE_FROZEN: u8 = 2;

/// The passes stop once no activation moved more than this between two of them …
pub const ACTIVATION_SETTLED: f64 = 0.01;

/// … or the cost fell by less than this fraction (the majorizer's cost only falls; a flat
/// optimum lets activations drift with no gain).
pub const OBJECTIVE_SETTLED: f64 = 1e-3;

/// An EMG channel the cycle problem tracks.
#[derive(Debug, Clone)]
pub struct TrackedChannel {
    pub name: String,
    /// Indices of the model muscles it stands for.
    pub muscles: Vec<usize>,
    /// Normalised envelope at every analysed frame (NaN where unknown).
    pub envelope: Vec<f64>,
}

/// The time axis of a cycle problem.
#[derive(Debug, Clone, Copy)]
pub struct CycleTimes<'a> {
    /// Frame times (s).
    pub times: &'a [f64],
    /// The stride's period (s) when the ends are periodic; None leaves them free.
    pub period_s: Option<f64>,
    /// Model joints a leg's problem must not wrap across (see [`Ends::free_joints`]).
    pub free_joints: &'a [usize],
    /// Per frame, per model joint: kinetics not physical (see [`Ends::masked`]).
    pub masked: &'a [Vec<bool>],
}

/// How a cycle's ends meet.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ends {
    /// The stride's period (s) when its ends are periodic; None leaves them free.
    pub period_s: Option<f64>,
    /// Model joints of the legs that keep free ends. The pipeline frees the other leg than
    /// the stride's foot's: a stride starts and ends at its foot's heel strikes, where that
    /// leg's moments are small and slow, but the other leg is then in push-off, whose moments
    /// change too fast for two consecutive steps to meet (on the Rajagopal trial its foot is
    /// also off the plates at 0–14 %: wrapped, its ankle needed up to 62 N·m of reserve at the
    /// wrap; subject01's compliant tendons did not settle). It also frees a leg whose
    /// kinetics are masked at the first or last frame (the stride's foot landing off the
    /// plates).
    pub free_joints: Vec<usize>,
    /// Per frame, per model joint: the kinetics step there, not physical (the pipeline gives
    /// the frames of a marker jump). A leg's frame whose joints are masked is decoupled from
    /// its neighbours (no activation dynamics into or out of it, solved as a frame of its
    /// own), so that its moments, which may need what no muscle gives, do not spread reserves
    /// over the frames around it (walking2's jump: 64 frames with reserves instead of the
    /// frames' 6). Empty: none.
    pub masked: Vec<Vec<bool>>,
}

impl Ends {
    /// The ends of a cycle whose kinetics `mask` judges, frame by frame at `times`: `period_s`
    /// (None: free ends), free ends for a leg whose kinetics are masked at the first or last
    /// frame (the foot landing off the plates: the wrap would tie its moments there, which
    /// lack the reaction, to measured ones — walking2: 13–16 N·m of hip reserve at the wrap),
    /// and the frames of a marker jump decoupled. A foot in stance off the plates is not
    /// decoupled: its leg's moments lack the reaction but do not step, so the activation
    /// dynamics may run through them.
    pub fn of_mask(period_s: Option<f64>, mask: &crate::dynamics::consistency::KineticsMask, times: &[f64]) -> Ends {
        use crate::dynamics::consistency::MaskReason;
        let last = times.len().saturating_sub(1);
        let joints = mask.joints.iter().map(Vec::len).max().unwrap_or(0);
        let free_joints = (0..joints)
            .filter(|&ji| mask.joint(0, ji) || mask.joint(last, ji))
            .collect();
        let jumps: Vec<(f64, f64)> = mask
            .runs
            .iter()
            .filter(|r| r.reason == MaskReason::MarkerJump)
            .map(|r| (r.start_s, r.end_s))
            .collect();
        let masked = mask
            .joints
            .iter()
            .zip(times)
            .map(|(row, &t)| {
                let inside = jumps.iter().any(|&(a, b)| t >= a - 1e-9 && t <= b + 1e-9);
                row.iter().map(|&m| m && inside).collect()
            })
            .collect();
        Ends {
            period_s,
            free_joints,
            masked,
        }
    }
}

impl From<Option<f64>> for Ends {
    fn from(period_s: Option<f64>) -> Ends {
        Ends {
            period_s,
            ..Ends::default()
        }
    }
}

pub use super::report::{CycleReport, KktResidual};

/// A cycle solution: the frames as static optimization writes them, and the excitations.
#[derive(Debug, Clone)]
pub struct CycleSolution {
    pub frames: Vec<SoFrame>,
    /// Excitation per frame and muscle (mean of the intervals either side of the frame).
    pub excitations: Vec<Vec<f64>>,
    pub report: CycleReport,
    /// Each component's problem data and clarabel's answer (x, z, s), for checks.
    pub problems: Vec<ProblemSnapshot>,
}

/// A clarabel problem with its answer.
#[derive(Debug, Clone)]
pub struct ProblemSnapshot {
    pub p: CscMatrix<f64>,
    pub q: Vec<f64>,
    pub a: CscMatrix<f64>,
    pub b: Vec<f64>,
    /// Rows of the zero cone, of the nonnegative cone, then power cones of 3 rows each or
    /// (`CubicCone::Soc`) second-order cones of 3 rows each.
    pub zero_rows: usize,
    pub nonnegative_rows: usize,
    pub power_cones: usize,
    pub second_order_cones: usize,
    pub x: Vec<f64>,
    pub z: Vec<f64>,
    pub s: Vec<f64>,
}

/// One interval of the activation dynamics: frames `from` → `to`, `dt` seconds apart.
#[derive(Debug, Clone, Copy)]
struct Interval {
    from: usize,
    to: usize,
    dt: f64,
}

/// The intervals between consecutive frames, the wrap interval of a periodic cycle (the last
/// frame to the first frame more than a period after frame 0's phase), and the frames tied
/// by equality when the wrap lands on a frame.
fn intervals(t: &CycleTimes) -> (Vec<Interval>, Option<(usize, usize)>) {
    let n = t.times.len();
    let mut out: Vec<Interval> = (0..n.saturating_sub(1))
        .map(|k| Interval {
            from: k,
            to: k + 1,
            dt: t.times[k + 1] - t.times[k],
        })
        .collect();
    let mut tie = None;
    if let (Some(period), true) = (t.period_s, n >= 3) {
        let last = t.times[n - 1];
        // The first frame whose next-cycle instant is at or after the last frame.
        if let Some(j) = (0..n - 1).find(|&j| t.times[j] + period >= last - 1e-9) {
            let dt = t.times[j] + period - last;
            if dt < 1e-6 {
                tie = Some((n - 1, j));
            } else {
                out.push(Interval { from: n - 1, to: j, dt });
            }
        }
    }
    (out, tie)
}

/// Variable layout: per frame a block (a, r, t), then the tracking residuals u and the scales.
#[derive(Debug, Clone, Copy)]
struct Layout {
    nm: usize,
    nd: usize,
    nr: usize,
    nt: usize,
    /// The cubic cost's second variable (y² ≤ w, w² ≤ t y) with `CubicCone::Soc`.
    nw: usize,
    frames: usize,
    /// The excitations enter the problem (their cost, or EMG tracking): τ of each interval is
    /// fixed by the rate's sign and re-read between passes.
    signs: bool,
    pairs: usize,
    intervals: usize,
    channels: usize,
}

impl Layout {
    fn block(&self) -> usize {
        self.nm + self.nr + self.nt + self.nw
    }
    fn a(&self, n: usize, m: usize) -> usize {
        n * self.block() + m
    }
    fn r(&self, n: usize, k: usize) -> usize {
        n * self.block() + self.nm + k
    }
    fn t(&self, n: usize, m: usize) -> usize {
        n * self.block() + self.nm + self.nr + m
    }
    fn w(&self, n: usize, m: usize) -> usize {
        n * self.block() + self.nm + self.nr + self.nt + m
    }
    fn u(&self, i: usize, p: usize) -> usize {
        self.frames * self.block() + i * self.pairs + p
    }
    fn scale(&self, c: usize) -> usize {
        self.frames * self.block() + self.intervals * self.pairs + c
    }
    fn n_var(&self) -> usize {
        self.scale(self.channels)
    }
}

/// An upper-triangular matrix built by summing entries (fixed pattern: zeros are kept).
struct UpperSum {
    cols: Vec<std::collections::BTreeMap<usize, f64>>,
}

impl UpperSum {
    fn new(n: usize) -> UpperSum {
        UpperSum {
            cols: vec![Default::default(); n],
        }
    }
    fn push(&mut self, row: usize, col: usize, v: f64) {
        let (r, c) = if row <= col { (row, col) } else { (col, row) };
        *self.cols[c].entry(r).or_insert(0.0) += v;
    }
    fn build(self) -> CscMatrix<f64> {
        let n = self.cols.len();
        let mut m = Csc::new(n, n);
        for (c, col) in self.cols.into_iter().enumerate() {
            for (r, v) in col {
                m.push(r, c, v);
            }
        }
        m.build()
    }
}

/// Rows of one cone family: (column, value) entries and the right-hand side.
#[derive(Default)]
struct Rows {
    rows: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
}

impl Rows {
    fn push(&mut self, entries: Vec<(usize, f64)>, b: f64) {
        self.rows.push(entries);
        self.b.push(b);
    }
}

/// P, q, A, b and the rows of the zero cone, the nonnegative cone and the power cones.
type CycleData = (CscMatrix<f64>, Vec<f64>, CscMatrix<f64>, Vec<f64>, [usize; 4]);

/// Muscles and the DOFs only they cross: the whole-cycle problem splits into one independent
/// problem per component (one per leg), solved side by side.
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    pub muscles: Vec<usize>,
    pub dofs: Vec<usize>,
}

/// The components of a geometry's muscle–DOF graph (a muscle and a DOF are joined when the
/// muscle crosses the DOF's joint), in order of their first muscle; DOFs no muscle crosses
/// join the first component (their rows hold only reserves).
pub fn components(geo: &MuscleGeometry) -> Vec<Component> {
    let (nm, nd) = (geo.set.muscles.len(), geo.dofs.len());
    // Union–find over muscles 0..nm and DOFs nm..nm+nd.
    let mut parent: Vec<usize> = (0..nm + nd).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for m in 0..nm {
        for k in 0..nd {
            if geo.crosses(m, k) {
                let (a, b) = (root(&mut parent, m), root(&mut parent, nm + k));
                parent[a] = b;
            }
        }
    }
    let mut out: Vec<(usize, Component)> = Vec::new();
    for m in 0..nm {
        let r = root(&mut parent, m);
        match out.iter_mut().find(|(root, _)| *root == r) {
            Some((_, c)) => c.muscles.push(m),
            None => out.push((
                r,
                Component {
                    muscles: vec![m],
                    dofs: Vec::new(),
                },
            )),
        }
    }
    for k in 0..nd {
        let r = root(&mut parent, nm + k);
        match out.iter_mut().find(|(root, _)| *root == r) {
            Some((_, c)) => c.dofs.push(k),
            None => {
                if let Some((_, c)) = out.first_mut() {
                    c.dofs.push(k)
                }
            }
        }
    }
    out.into_iter().map(|(_, c)| c).collect()
}

/// The whole-cycle problem of one cost over one component, with its reusable solver.
pub(crate) struct CycleSolver<'a> {
    cost: Cost,
    settings: SoSettings,
    frames: &'a [FrameProblem],
    component: Component,
    intervals: Vec<Interval>,
    tie: Option<(usize, usize)>,
    layout: Layout,
    tracked: &'a [TrackedChannel],
    /// (channel, local muscle) of every tracking pair.
    pairs: Vec<(usize, usize)>,
    /// Rate sign per (interval, local muscle): true while activating (τ_act).
    rising: Vec<bool>,
    /// Per (interval, local muscle): how often its rate sign changed between passes.
    flips: Vec<u8>,
    /// Frames no interval touches (decoupled): their cost is the activation's, whatever
    /// `cost_variable` says, and their excitation their activation.
    isolated: Vec<bool>,
    solver: Option<DefaultSolver<f64>>,
    snapshot: Option<ProblemSnapshot>,
}

/// One component's answer, in its local muscle and DOF order.
pub(crate) struct Part {
    activations: Vec<Vec<f64>>,
    reserves: Vec<Vec<f64>>,
    excitations: Vec<Vec<f64>>,
    report: CycleReport,
    problem: ProblemSnapshot,
}

impl<'a> CycleSolver<'a> {
    /// The problem of `cost` over `frames` for one component.
    fn new(
        frames: &'a [FrameProblem],
        component: Component,
        (times, decoupled): (&CycleTimes, &[bool]),
        cost: Cost,
        s: &SoSettings,
        tracked: &'a [TrackedChannel],
    ) -> CycleSolver<'a> {
        let (mut intervals, mut tie) = intervals(times);
        // A decoupled frame keeps no interval (see `Ends::masked`).
        let off = |n: usize| decoupled.get(n).copied().unwrap_or(false);
        intervals.retain(|iv| !off(iv.from) && !off(iv.to));
        tie = tie.filter(|&(a, b)| !off(a) && !off(b));
        let mut isolated = vec![true; frames.len()];
        for iv in &intervals {
            isolated[iv.from] = false;
            isolated[iv.to] = false;
        }
        if let Some((a, b)) = tie {
            isolated[a] = false;
            isolated[b] = false;
        }
        let pairs: Vec<(usize, usize)> = tracked
            .iter()
            .enumerate()
            .flat_map(|(c, ch)| {
                let component = &component;
                ch.muscles
                    .iter()
                    .filter_map(move |m| component.muscles.iter().position(|x| x == m).map(|local| (c, local)))
            })
            .collect();
        let (nm, nd) = (component.muscles.len(), component.dofs.len());
        let layout = Layout {
            nm,
            nd,
            nr: if s.reserves { nd } else { 0 },
            nt: if cost == Cost::Ciams { nm } else { 0 },
            nw: if cost == Cost::Ciams && s.cubic_cone == CubicCone::Soc {
                nm
            } else {
                0
            },
            frames: frames.len(),
            signs: !pairs.is_empty() || (cost == Cost::Sinmf && s.cost_variable == CostVariable::Excitation),
            pairs: pairs.len(),
            intervals: intervals.len(),
            channels: tracked.len(),
        };
        // First guess of the rate signs: a tracked muscle's envelope's slope, else rising.
        let rising: Vec<bool> = intervals
            .iter()
            .flat_map(|iv| {
                let pairs = &pairs;
                (0..nm).map(move |m| match pairs.iter().find(|p| p.1 == m) {
                    Some(&(c, _)) => {
                        let e = &tracked[c].envelope;
                        !(e[iv.to] < e[iv.from])
                    }
                    None => true,
                })
            })
            .collect();
        CycleSolver {
            cost,
            settings: *s,
            frames,
            component,
            intervals,
            tie,
            layout,
            tracked,
            pairs,
            flips: vec![0; rising.len()],
            rising,
            isolated,
            solver: None,
            snapshot: None,
        }
    }

    /// Excitation coefficients of interval `iv` for a muscle: e = c0 a_from + c1 a_to.
    fn excitation_coefficients(&self, iv: &Interval, rising: bool) -> (f64, f64) {
        let tau = if rising {
            self.settings.activation_time_constant_s
        } else {
            self.settings.deactivation_time_constant_s
        };
        (0.5 - tau / iv.dt, 0.5 + tau / iv.dt)
    }

    /// The problem data with channels `held_out` untracked.
    fn data(&self, held_out: &[usize]) -> CycleData {
        let l = self.layout;
        let s = &self.settings;
        let nv = l.n_var();
        let eps = 1e-8;
        // Upper triangle, entries summed (the excitation cost couples consecutive frames).
        let mut p = UpperSum::new(nv);
        let mut q = vec![0.0; nv];
        let excitation_cost = self.cost == Cost::Sinmf && s.cost_variable == CostVariable::Excitation;
        for (n, fp) in self.frames.iter().enumerate() {
            for m in 0..l.nm {
                let v = match self.cost {
                    Cost::Sinmf if !excitation_cost || self.isolated[n] => {
                        let k = sinmf_weight(s, &fp.h, self.component.muscles[m]);
                        2.0 * k * k + 2.0 * eps
                    }
                    _ => 2.0 * eps,
                };
                p.push(l.a(n, m), l.a(n, m), v);
            }
            for k in 0..l.nr {
                p.push(l.r(n, k), l.r(n, k), 2.0 * s.reserve_weight);
            }
            for m in 0..l.nt {
                q[l.t(n, m)] = 1.0;
            }
        }
        if excitation_cost {
            // Σ (k e)² with e = c0 a_from + c1 a_to: P += 2 k² c cᵀ on (a_from, a_to).
            for (i, iv) in self.intervals.iter().enumerate() {
                for m in 0..l.nm {
                    let k0 = sinmf_weight(s, &self.frames[iv.from].h, self.component.muscles[m]);
                    let k1 = sinmf_weight(s, &self.frames[iv.to].h, self.component.muscles[m]);
                    let k = 0.5 * (k0 + k1);
                    let (c0, c1) = self.excitation_coefficients(iv, self.rising[i * l.nm + m]);
                    let (x0, x1) = (l.a(iv.from, m), l.a(iv.to, m));
                    p.push(x0, x0, 2.0 * k * k * c0 * c0);
                    p.push(x1, x1, 2.0 * k * k * c1 * c1);
                    p.push(x0, x1, 2.0 * k * k * c0 * c1);
                }
            }
        }
        for (i, iv) in self.intervals.iter().enumerate() {
            for (pi, &(c, _)) in self.pairs.iter().enumerate() {
                let env = &self.tracked[c].envelope;
                let known = env[iv.from].is_finite() && env[iv.to].is_finite();
                let w = if known && !held_out.contains(&c) {
                    s.emg_weight
                } else {
                    eps
                };
                p.push(l.u(i, pi), l.u(i, pi), 2.0 * w);
            }
        }
        for c in 0..l.channels {
            p.push(l.scale(c), l.scale(c), 2.0 * eps);
        }
        let (zero, nonneg, power) = self.constraint_rows();
        let cubic_cones = power.rows.len() / 3;
        let counts = if l.nw > 0 {
            [zero.rows.len(), nonneg.rows.len(), 0, cubic_cones]
        } else {
            [zero.rows.len(), nonneg.rows.len(), cubic_cones, 0]
        };
        let mut a = Csc::new(zero.rows.len() + nonneg.rows.len() + power.rows.len(), nv);
        let mut b = Vec::new();
        for (r, row) in zero.rows.iter().chain(&nonneg.rows).chain(&power.rows).enumerate() {
            for &(c, v) in row {
                a.push(r, c, v);
            }
        }
        b.extend(zero.b);
        b.extend(nonneg.b);
        b.extend(power.b);
        (p.build(), q, a.build(), b, counts)
    }

    /// The constraint rows: equalities (equations of motion, EMG residual definitions, a tied
    /// periodic frame), inequalities (activation bounds and dynamics, scale bounds) and the
    /// CIAMS power cones.
    fn constraint_rows(&self) -> (Rows, Rows, Rows) {
        let l = self.layout;
        let s = &self.settings;
        let (mut zero, mut nonneg, mut power) = (Rows::default(), Rows::default(), Rows::default());
        for (n, fp) in self.frames.iter().enumerate() {
            for k in 0..l.nd {
                let (dof, muscles) = (self.component.dofs[k], &self.component.muscles);
                let mut row: Vec<(usize, f64)> = (0..l.nm).map(|m| (l.a(n, m), fp.red.e[(dof, muscles[m])])).collect();
                if l.nr > 0 {
                    row.push((l.r(n, k), 1.0));
                }
                zero.push(row, fp.red.tau[dof]);
            }
        }
        for (i, iv) in self.intervals.iter().enumerate() {
            // u = e − s ε, the EMG residual, with the interval's excitation e = ā + τ ȧ
            // (τ by the last pass's sign of ȧ).
            for (pi, &(c, m)) in self.pairs.iter().enumerate() {
                let (c0, c1) = self.excitation_coefficients(iv, self.rising[i * l.nm + m]);
                let env = &self.tracked[c].envelope;
                let mid = 0.5 * (env[iv.from] + env[iv.to]);
                let mid = if mid.is_finite() { mid } else { 0.0 };
                zero.push(
                    vec![
                        (l.u(i, pi), 1.0),
                        (l.a(iv.from, m), -c0),
                        (l.a(iv.to, m), -c1),
                        (l.scale(c), mid),
                    ],
                    0.0,
                );
            }
        }
        if let Some((last, first)) = self.tie {
            for m in 0..l.nm {
                zero.push(vec![(l.a(last, m), 1.0), (l.a(first, m), -1.0)], 0.0);
            }
        }
        let (ta, td) = (s.activation_time_constant_s, s.deactivation_time_constant_s);
        // 0 ≤ a ≤ 1 carries over an interval with Δt < 2 τ_act (both bounds of the rate):
        // a_to ≥ a_from (1 − Δt/2τ_d)/(1 + Δt/2τ_d) ≥ 0 and a_to ≤ 1 when a_from ≤ 1. The
        // bounds are stated only at frames no such interval leads into (the first).
        let mut bounded_by_dynamics = vec![false; l.frames];
        for iv in &self.intervals {
            if iv.from != iv.to && iv.dt < 2.0 * ta && iv.to > iv.from {
                bounded_by_dynamics[iv.to] = true;
            }
        }
        for n in (0..l.frames).filter(|&n| !bounded_by_dynamics[n]) {
            for m in 0..l.nm {
                nonneg.push(vec![(l.a(n, m), -1.0)], 0.0);
                nonneg.push(vec![(l.a(n, m), 1.0)], 1.0);
            }
        }
        for iv in &self.intervals {
            for m in 0..l.nm {
                // (a1 − a0) + Δt (a0 + a1)/(2 τ_act) ≤ Δt/τ_act: ȧ ≤ (1 − ā)/τ_act.
                let (ka, kd) = (iv.dt / (2.0 * ta), iv.dt / (2.0 * td));
                nonneg.push(vec![(l.a(iv.from, m), ka - 1.0), (l.a(iv.to, m), ka + 1.0)], iv.dt / ta);
                // −(a1 − a0) − Δt (a0 + a1)/(2 τ_deact) ≤ 0: ȧ ≥ −ā/τ_deact.
                nonneg.push(vec![(l.a(iv.from, m), 1.0 - kd), (l.a(iv.to, m), -1.0 - kd)], 0.0);
            }
        }
        for (c, ch) in self.tracked.iter().enumerate() {
            let peak = ch
                .envelope
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            nonneg.push(vec![(l.scale(c), -1.0)], 0.0);
            // s ε ≤ 1: the scaled envelope is an excitation.
            nonneg.push(vec![(l.scale(c), 1.0)], if peak > 0.0 { 1.0 / peak } else { 1.0 });
        }
        if self.cost == Cost::Ciams {
            for (n, fp) in self.frames.iter().enumerate() {
                for m in 0..l.nm {
                    let f = fp.h.flv[self.component.muscles[m]];
                    if l.nw == 0 {
                        // (t, 1, f a) ∈ K_pow(1/3): t ≥ (f a)³.
                        power.push(vec![(l.t(n, m), -1.0)], 0.0);
                        power.push(vec![], 1.0);
                        power.push(vec![(l.a(n, m), -f)], 0.0);
                    } else {
                        // As frame by frame: (w + 1, 2y, w − 1) ∈ SOC: y² ≤ w, and
                        // (t + y, 2w, t − y) ∈ SOC: w² ≤ t y, with y = f a; so t ≥ y³.
                        let (a, t, w) = (l.a(n, m), l.t(n, m), l.w(n, m));
                        power.push(vec![(w, -1.0)], 1.0);
                        power.push(vec![(a, -2.0 * f)], 0.0);
                        power.push(vec![(w, -1.0)], -1.0);
                        power.push(vec![(t, -1.0), (a, -f)], 0.0);
                        power.push(vec![(w, -2.0)], 0.0);
                        power.push(vec![(t, -1.0), (a, f)], 0.0);
                    }
                }
            }
        }
        (zero, nonneg, power)
    }

    fn clarabel_settings(&self, tolerance: f64) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: self.settings.max_iterations,
            tol_gap_abs: tolerance,
            tol_gap_rel: tolerance,
            tol_feas: tolerance,
            ..DefaultSettings::default()
        }
    }

    /// One clarabel solve of the current data (built on the first call, updated after).
    fn solve_once(&mut self, held_out: &[usize]) -> Result<(SolverReport, u32)> {
        let (p, q, a, b, counts) = self.data(held_out);
        let cones: Vec<SupportedConeT<f64>> = [
            SupportedConeT::ZeroConeT(counts[0]),
            SupportedConeT::NonnegativeConeT(counts[1]),
        ]
        .into_iter()
        .chain((0..counts[2]).map(|_| SupportedConeT::PowerConeT(1.0 / 3.0)))
        .chain((0..counts[3]).map(|_| SupportedConeT::SecondOrderConeT(3)))
        .collect();
        let solver = match &mut self.solver {
            Some(sv) => {
                sv.update_P(&p.nzval)
                    .and_then(|_| sv.update_q(&q))
                    .and_then(|_| sv.update_A(&a.nzval))
                    .and_then(|_| sv.update_b(&b))
                    .map_err(|e| Error::Numerical(format!("whole-cycle solve: clarabel update failed: {e}")))?;
                sv
            }
            None => {
                let sv = DefaultSolver::new(&p, &q, &a, &b, &cones, self.clarabel_settings(self.settings.tolerance))
                    .map_err(|e| Error::Numerical(format!("whole-cycle solve: clarabel setup failed: {e}")))?;
                self.solver.insert(sv)
            }
        };
        solver.solve();
        let mut report = SolverReport {
            status: solver.solution.status,
            retried: false,
            polished: false,
        };
        let mut iterations = solver.solution.iterations;
        let mut answer = (
            solver.solution.x.clone(),
            solver.solution.z.clone(),
            solver.solution.s.clone(),
        );
        if !matches!(report.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            // As frame by frame: one retry from scratch with a 10 × looser tolerance.
            let mut sv = DefaultSolver::new(
                &p,
                &q,
                &a,
                &b,
                &cones,
                self.clarabel_settings(self.settings.tolerance * 10.0),
            )
            .map_err(|e| Error::Numerical(format!("whole-cycle solve: clarabel setup failed: {e}")))?;
            sv.solve();
            report = SolverReport {
                status: sv.solution.status,
                retried: true,
                polished: false,
            };
            iterations += sv.solution.iterations;
            answer = (sv.solution.x.clone(), sv.solution.z.clone(), sv.solution.s.clone());
        }
        self.snapshot = Some(ProblemSnapshot {
            p,
            q,
            a,
            b,
            zero_rows: counts[0],
            nonnegative_rows: counts[1],
            power_cones: counts[2],
            second_order_cones: counts[3],
            x: answer.0,
            z: answer.1,
            s: answer.2,
        });
        Ok((report, iterations))
    }

    /// Solve with channels `held_out` (indices into the tracked channels) not tracked.
    fn solve(&mut self, held_out: &[usize]) -> Result<Part> {
        let t0 = std::time::Instant::now();
        let passes_max = if self.layout.signs { TRACKING_PASSES } else { 1 };
        let (mut report, mut iterations, mut passes, mut changes) = (None, 0, 0, 0);
        let mut previous: Option<(Vec<f64>, f64)> = None;
        let mut activation_change = 0.0;
        let mut settled = !self.layout.signs;
        // The last solved pass: a later pass has the same constraints (only P and q follow the
        // rate signs), so its failure is numerical and that pass stands (walking2, excitation
        // cost: pass 2 "PrimalInfeasible" after pass 1 solved, with its kilo-newton-metre
        // reserves at a marker jump).
        let mut last_solved: Option<(SolverReport, ProblemSnapshot)> = None;
        let mut failed_pass = None;
        for _ in 0..passes_max {
            let (r, it) = self.solve_once(held_out)?;
            iterations += it;
            passes += 1;
            report = Some(r);
            if !matches!(r.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                if let Some((solved, snapshot)) = last_solved.take() {
                    (report, self.snapshot, failed_pass, settled) = (Some(solved), Some(snapshot), Some(r), false);
                }
                break;
            }
            if !self.layout.signs {
                break;
            }
            last_solved = self.snapshot.clone().map(|snapshot| (r, snapshot));
            changes = self.update_signs();
            // Settled: no sign changed, the activations moved less than ACTIVATION_SETTLED, or
            // the cost fell by less than OBJECTIVE_SETTLED (relative) since the last pass.
            let (x, cost) = self
                .snapshot
                .as_ref()
                .map(|s| (s.x.clone(), objective_value(s)))
                .unwrap_or_default();
            let l = self.layout;
            let moved = previous.as_ref().map_or(f64::INFINITY, |(p, _): &(Vec<f64>, f64)| {
                (0..l.frames * l.block())
                    .map(|i| (x[i] - p[i]).abs())
                    .fold(0.0, f64::max)
            });
            let fell = previous
                .as_ref()
                .map_or(f64::INFINITY, |(_, c)| (c - cost) / cost.abs().max(1e-12));
            activation_change = moved;
            if changes == 0 || moved < ACTIVATION_SETTLED || fell.abs() < OBJECTIVE_SETTLED {
                settled = true;
                break;
            }
            previous = Some((x, cost));
        }
        let (Some(report), Some(snapshot)) = (report, self.snapshot.clone()) else {
            return Err(Error::Numerical("whole-cycle solve: no pass ran".into()));
        };
        let l = self.layout;
        let x = &snapshot.x;
        let activations: Vec<Vec<f64>> = (0..l.frames)
            .map(|n| (0..l.nm).map(|m| x[l.a(n, m)].clamp(0.0, 1.0)).collect())
            .collect();
        let reserves: Vec<Vec<f64>> = (0..l.frames)
            .map(|n| (0..l.nd).map(|k| if l.nr > 0 { x[l.r(n, k)] } else { 0.0 }).collect())
            .collect();
        let excitations = excitations(&self.intervals, l.frames, l.nm, &self.settings, |n, m| {
            activations[n][m]
        });
        let tracked_here: Vec<usize> = (0..self.tracked.len())
            .filter(|c| !held_out.contains(c) && self.pairs.iter().any(|p| p.0 == *c))
            .collect();
        let report = CycleReport {
            frames: l.frames,
            components: 1,
            intervals: self.intervals.len(),
            periodic: self.tie.is_some() || self.intervals.iter().any(|iv| iv.to <= iv.from),
            decoupled_frames: self.isolated.iter().filter(|&&i| i).count(),
            periodic_legs: Vec::new(),
            settled,
            failed_pass,
            activation_time_constant_s: self.settings.activation_time_constant_s,
            deactivation_time_constant_s: self.settings.deactivation_time_constant_s,
            variables: l.n_var(),
            constraints: snapshot.b.len(),
            solver_status: report,
            iterations,
            kkt: kkt_residual(&snapshot),
            passes,
            sign_changes_last_pass: changes,
            activation_change_last_pass: if passes > 1 { activation_change } else { 0.0 },
            emg_scales: tracked_here
                .iter()
                .map(|&c| (self.tracked[c].name.clone(), x[l.scale(c)]))
                .collect(),
            held_out: held_out.iter().map(|&c| self.tracked[c].name.clone()).collect(),
            solve_ms: t0.elapsed().as_secs_f64() * 1e3,
        };
        Ok(Part {
            activations,
            reserves,
            excitations,
            report,
            problem: snapshot,
        })
    }

    /// Re-read the rate signs of the tracked muscles from the last answer; how many changed.
    fn update_signs(&mut self) -> usize {
        let l = self.layout;
        let Some(x) = self.snapshot.as_ref().map(|s| &s.x) else {
            return 0;
        };
        let mut changed = 0;
        for (i, iv) in self.intervals.iter().enumerate() {
            for m in 0..l.nm {
                let rate = x[l.a(iv.to, m)] - x[l.a(iv.from, m)];
                // A flat interval keeps its sign (either τ gives nearly the same excitation).
                if rate.abs() < 1e-4 {
                    continue;
                }
                let rising = rate > 0.0;
                let k = i * l.nm + m;
                // A sign that has gone back and forth stays: the rate there is about zero,
                // where either τ gives nearly the same excitation, and re-reading it only
                // makes the passes oscillate.
                if self.rising[k] != rising && self.flips[k] < FLIPS_BEFORE_FROZEN {
                    self.rising[k] = rising;
                    self.flips[k] += 1;
                    changed += 1;
                }
            }
        }
        changed
    }
}

/// Excitation per frame and muscle: per interval e = ā + τ ȧ (τ by the sign of ȧ), averaged
/// over the intervals that touch the frame, within [0, 1]; a frame none touches, its
/// activation.
fn excitations(
    intervals: &[Interval],
    frames: usize,
    nm: usize,
    s: &SoSettings,
    activation: impl Fn(usize, usize) -> f64,
) -> Vec<Vec<f64>> {
    let mut sum = vec![vec![0.0; nm]; frames];
    let mut count = vec![0usize; frames];
    for iv in intervals {
        for m in 0..nm {
            let (a0, a1) = (activation(iv.from, m), activation(iv.to, m));
            let rate = (a1 - a0) / iv.dt;
            let tau = if rate > 0.0 {
                s.activation_time_constant_s
            } else {
                s.deactivation_time_constant_s
            };
            let e = (0.5 * (a0 + a1) + tau * rate).clamp(0.0, 1.0);
            sum[iv.from][m] += e;
            sum[iv.to][m] += e;
        }
        count[iv.from] += 1;
        count[iv.to] += 1;
    }
    sum.into_iter()
        .zip(count)
        .enumerate()
        .map(|(n, (row, c))| {
            row.into_iter()
                .enumerate()
                // A frame no interval touches: no dynamics, its excitation is its activation.
                .map(|(m, v)| {
                    if c > 0 {
                        v / c as f64
                    } else {
                        activation(n, m).clamp(0.0, 1.0)
                    }
                })
                .collect()
        })
        .collect()
}

/// ½xᵀPx + qᵀx at a snapshot's answer (P its upper triangle).
fn objective_value(p: &ProblemSnapshot) -> f64 {
    let mut v = 0.0;
    for c in 0..p.p.n {
        for idx in p.p.colptr[c]..p.p.colptr[c + 1] {
            let (r, w) = (p.p.rowval[idx], p.p.nzval[idx]);
            let term = w * p.x[r] * p.x[c];
            v += if r == c { 0.5 * term } else { term };
        }
    }
    v + p.q.iter().zip(&p.x).map(|(q, x)| q * x).sum::<f64>()
}

/// The KKT residuals of a conic problem min ½xᵀPx + qᵀx s.t. Ax + s = b, s ∈ K at (x, z, s),
/// P stored as its upper triangle (clarabel's convention), computed from the data alone.
pub fn kkt_residual(p: &ProblemSnapshot) -> KktResidual {
    let n = p.x.len();
    let mut px = vec![0.0; n];
    for c in 0..p.p.n {
        for idx in p.p.colptr[c]..p.p.colptr[c + 1] {
            let (r, v) = (p.p.rowval[idx], p.p.nzval[idx]);
            px[r] += v * p.x[c];
            if r != c {
                px[c] += v * p.x[r];
            }
        }
    }
    let mut ax = vec![0.0; p.b.len()];
    let mut atz = vec![0.0; n];
    for c in 0..p.a.n {
        for idx in p.a.colptr[c]..p.a.colptr[c + 1] {
            let (r, v) = (p.a.rowval[idx], p.a.nzval[idx]);
            ax[r] += v * p.x[c];
            atz[c] += v * p.z[r];
        }
    }
    let amax = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let dual: Vec<f64> = (0..n).map(|i| px[i] + p.q[i] + atz[i]).collect();
    let primal: Vec<f64> = (0..p.b.len()).map(|i| ax[i] + p.s[i] - p.b[i]).collect();
    let gap: f64 = p.s.iter().zip(&p.z).map(|(s, z)| s * z).sum();
    let xpx: f64 = px.iter().zip(&p.x).map(|(a, b)| a * b).sum();
    let qx: f64 = p.q.iter().zip(&p.x).map(|(a, b)| a * b).sum();
    KktResidual {
        stationarity_rel: amax(&dual) / (1.0 + amax(&px).max(amax(&p.q)).max(amax(&atz))),
        primal_rel: amax(&primal) / (1.0 + amax(&ax).max(amax(&p.b))),
        complementarity_rel: gap.abs() / (1.0 + xpx.abs() + qx.abs()),
    }
}

/// Frame inputs of every frame of a motion.
pub fn inputs<'a>(
    geo: &'a MuscleGeometry,
    motion: &'a crate::kinematics::Motion,
    dynamics: &'a crate::dynamics::inverse::Dynamics,
) -> Vec<FrameInput<'a>> {
    (0..geo.frames.len())
        .map(|n| static_opt::input(geo, motion, dynamics, n))
        .collect()
}

/// Solve every component with the same held-out channels, side by side on their own threads.
fn solve_parts(solvers: &mut [CycleSolver], held_out: &[usize]) -> Result<Vec<Part>> {
    if solvers.len() == 1 {
        return solvers.iter_mut().map(|s| s.solve(held_out)).collect();
    }
    std::thread::scope(|scope| {
        let handles: Vec<_> = solvers
            .iter_mut()
            .map(|s| scope.spawn(move || s.solve(held_out)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(Error::Numerical(
                        "whole-cycle solve: a component's solve panicked".into(),
                    ))
                })
            })
            .collect()
    })
}

/// The leg of a DOF, by its name's side prefix (`r_`, `l_`).
fn leg_of(dof: &crate::muscle::geometry::LegDof) -> &'static str {
    if dof.name.starts_with("l_") { "left" } else { "right" }
}

/// The components' answers as one: every frame with its full activations and reserves
/// (forces, joint reactions and the equations-of-motion residual), the excitations and the
/// reports combined (sums of sizes and iterations, the worst status and residuals).
fn merged(
    geo: &MuscleGeometry,
    inputs: &[FrameInput],
    frames: &[FrameProblem],
    (components, parts): (&[Component], Vec<Part>),
    (cost, s): (Cost, &SoSettings),
    solve_ms: f64,
) -> CycleSolution {
    let (nm, nd, n) = (geo.set.muscles.len(), geo.dofs.len(), frames.len());
    let mut a = vec![vec![f64::NAN; nm]; n];
    let mut r = vec![vec![0.0; nd]; n];
    let mut e = vec![vec![f64::NAN; nm]; n];
    for (c, part) in components.iter().zip(&parts) {
        for k in 0..n {
            for (local, &m) in c.muscles.iter().enumerate() {
                a[k][m] = part.activations[k][local];
                e[k][m] = part.excitations[k][local];
            }
            for (local, &d) in c.dofs.iter().enumerate() {
                r[k][d] = part.reserves[k][local];
            }
        }
    }
    let mut report = parts[0].report.clone();
    report.periodic_legs = components
        .iter()
        .zip(&parts)
        .filter(|(_, p)| p.report.periodic)
        .filter_map(|(c, _)| c.dofs.first().map(|&d| leg_of(&geo.dofs[d]).to_string()))
        .collect();
    for p in &parts[1..] {
        let q = &p.report;
        report.components += 1;
        report.variables += q.variables;
        report.constraints += q.constraints;
        report.iterations += q.iterations;
        report.periodic &= q.periodic;
        report.settled &= q.settled;
        report.decoupled_frames += q.decoupled_frames;
        report.passes = report.passes.max(q.passes);
        report.sign_changes_last_pass += q.sign_changes_last_pass;
        report.activation_change_last_pass = report.activation_change_last_pass.max(q.activation_change_last_pass);
        report.kkt.stationarity_rel = report.kkt.stationarity_rel.max(q.kkt.stationarity_rel);
        report.kkt.primal_rel = report.kkt.primal_rel.max(q.kkt.primal_rel);
        report.kkt.complementarity_rel = report.kkt.complementarity_rel.max(q.kkt.complementarity_rel);
        report.emg_scales.extend(q.emg_scales.iter().cloned());
        report.failed_pass = report.failed_pass.or(q.failed_pass);
        let ok = |st: SolverStatus| matches!(st, SolverStatus::Solved);
        if ok(report.solver_status.status) && !ok(q.solver_status.status) {
            report.solver_status = q.solver_status;
        }
    }
    report.solve_ms = solve_ms;
    let solved = parts.iter().all(|p| {
        matches!(
            p.report.solver_status.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    });
    let frames: Vec<SoFrame> = frames
        .iter()
        .enumerate()
        .map(|(k, fp)| {
            if solved {
                finished_frame(
                    geo,
                    &inputs[k],
                    fp,
                    (cost, s),
                    (a[k].clone(), r[k].clone()),
                    (report.solver_status, report.iterations),
                )
            } else {
                unsolved_frame(geo, fp, report.solver_status, report.iterations)
            }
        })
        .collect();
    if !solved {
        e = vec![vec![f64::NAN; nm]; n];
    }
    CycleSolution {
        frames,
        excitations: e,
        report,
        problems: parts.into_iter().map(|p| p.problem).collect(),
    }
}

/// The whole-cycle solution of one cost over a motion (see the module notes): `period_s` the
/// stride's period when its ends are periodic, `tracked` the EMG of the EMG-informed mode
/// (empty without it). `emg_holdout = <channel>` leaves that channel untracked; `all` also
/// solves once per channel without it (the solvers reused) for [`SoResult::holdout`].
#[allow(clippy::too_many_arguments)]
pub fn solve(
    geo: &MuscleGeometry,
    motion: &crate::kinematics::Motion,
    dynamics: &crate::dynamics::inverse::Dynamics,
    cost: Cost,
    s: &SoSettings,
    ms: &MuscleSettings,
    ends: impl Into<Ends>,
    tracked: &[TrackedChannel],
) -> Result<static_opt::SoResult> {
    solve_detailed(geo, motion, dynamics, cost, (s, ms), ends, tracked).map(|(so, _)| so)
}

/// [`solve`], also returning the main run's problems (one per [`Component`]) with clarabel's
/// answers, for checks of their optimality.
pub fn solve_detailed(
    geo: &MuscleGeometry,
    motion: &crate::kinematics::Motion,
    dynamics: &crate::dynamics::inverse::Dynamics,
    cost: Cost,
    (s, ms): (&SoSettings, &MuscleSettings),
    ends: impl Into<Ends>,
    tracked: &[TrackedChannel],
) -> Result<(static_opt::SoResult, Vec<ProblemSnapshot>)> {
    let ends: Ends = ends.into();
    s.validate()?;
    ms.validate()?;
    let inputs = inputs(geo, motion, dynamics);
    let n = inputs.len();
    if n < 2 || motion.times.len() != n {
        return Err(Error::Numerical(format!(
            "whole-cycle solve: {n} frame(s) and {} time(s); expected at least 2 of each, as many times as frames",
            motion.times.len()
        )));
    }
    if motion.times.windows(2).any(|w| !(w[1] > w[0])) {
        return Err(Error::Numerical(
            "whole-cycle solve: the frame times do not increase".into(),
        ));
    }
    if let Some(bad) = tracked.iter().find(|c| c.envelope.len() != n) {
        return Err(Error::Numerical(format!(
            "whole-cycle solve: EMG channel {} has {} envelope samples for {n} frames",
            bad.name,
            bad.envelope.len()
        )));
    }
    let times = CycleTimes {
        times: &motion.times,
        period_s: ends.period_s.filter(|_| s.periodic),
        free_joints: &ends.free_joints,
        masked: &ends.masked,
    };
    let held = held_out_channels(s, tracked)?;
    let pass = |stretch: Option<&[Vec<(f64, f64)>]>, holdout_all: bool| {
        let run = Run {
            geo,
            motion,
            dynamics,
            times: &times,
            tracked,
            held: &held,
        };
        run.pass((cost, s, ms), stretch, holdout_all)
    };
    let holdout_all = s.emg_holdout == crate::settings::EmgHoldout::All;
    if ms.tendon != crate::muscle::hill::Tendon::Compliant {
        let (main, holdout) = pass(None, holdout_all)?;
        return Ok(finish((cost, s, ms), main, holdout, None));
    }
    // Compliant tendons: static optimization's fixed point over whole-cycle solves — each
    // pass's tendon forces stretch the tendons of the next (under-relaxed; see
    // `static_opt::solve`), the first pass rigid.
    type Stretch = Option<Vec<Vec<(f64, f64)>>>;
    let mut stretch: Stretch = None;
    let mut tendon = static_opt::TendonIterations::default();
    let mut relax = static_opt::Relaxation::default();
    // The latest solved pass and the stretches it was solved with.
    let mut last: Option<(CycleSolution, Stretch)> = None;
    for k in 0..CYCLE_TENDON_PASSES {
        let (main, _) = pass(stretch.as_deref(), false)?;
        let solved = main.frames.iter().all(|f| f.status.solved());
        if !solved {
            // The iteration ends on the last solved pass (none solved: the fallback takes over).
            if last.is_none() {
                tendon.passes = k + 1;
                last = Some((main, stretch));
            }
            break;
        }
        let change = match &last {
            Some((prev, _)) => static_opt::largest_force_change_f0(geo, ms, &prev.frames, &main.frames),
            None => f64::INFINITY,
        };
        relax.changed(change);
        tendon.passes = k + 1;
        tendon.largest_change_f0 = change;
        tendon.largest_residual_f0 = stretch
            .as_deref()
            .map(|st| static_opt::equilibrium_residual_f0(geo, ms, &main.frames, st));
        tendon.converged = change < 0.01;
        let used = stretch.take();
        if tendon.converged || k + 1 == CYCLE_TENDON_PASSES {
            last = Some((main, used));
            break;
        }
        let target = static_opt::tendon_stretches(geo, ms, &motion.times, &main.frames);
        stretch = Some(match &used {
            None => target,
            Some(old) => relax.step(old, &target),
        });
        last = Some((main, used));
    }
    let (mut main, used) = last.ok_or_else(|| Error::Numerical("whole-cycle solve: no tendon pass ran".into()))?;
    let mut holdout = Vec::new();
    if holdout_all {
        // The hold-out runs need the solvers of the final pass: that pass once more, with them.
        (main, holdout) = pass(used.as_deref(), true)?;
    }
    Ok(finish((cost, s, ms), main, holdout, Some(tendon)))
}

/// Most whole-cycle passes of the compliant-tendon fixed point (each a full solve).
pub const CYCLE_TENDON_PASSES: usize = 20;

/// What one pass of the whole-cycle solve reads.
struct Run<'r, 'a> {
    geo: &'a MuscleGeometry,
    motion: &'a crate::kinematics::Motion,
    dynamics: &'a crate::dynamics::inverse::Dynamics,
    times: &'r CycleTimes<'r>,
    tracked: &'r [TrackedChannel],
    held: &'r [usize],
}

impl Run<'_, '_> {
    /// One whole-cycle solve with the tendons stretched by `stretch` (None: rigid), and with
    /// `holdout_all` the leave-one-channel-out runs (the solvers updated in place).
    fn pass(
        &self,
        (cost, s, ms): (Cost, &SoSettings, &MuscleSettings),
        stretch: Option<&[Vec<(f64, f64)>]>,
        holdout_all: bool,
    ) -> Result<(CycleSolution, Vec<static_opt::HoldoutRun>)> {
        let (geo, tracked) = (self.geo, self.tracked);
        let mut inputs = inputs(geo, self.motion, self.dynamics);
        if let Some(st) = stretch {
            for (i, st) in inputs.iter_mut().zip(st) {
                i.tendon_stretch = Some(st.as_slice());
            }
        }
        let frames: Vec<FrameProblem> = inputs.iter().map(|i| frame_problem(geo, i, s, ms)).collect();
        let components = components(geo);
        let mut solvers: Vec<CycleSolver> = components
            .iter()
            .map(|c| {
                let free = c
                    .dofs
                    .iter()
                    .any(|&d| self.times.free_joints.contains(&geo.dofs[d].joint));
                let times = CycleTimes {
                    period_s: self.times.period_s.filter(|_| !free),
                    ..*self.times
                };
                let decoupled: Vec<bool> = (0..frames.len())
                    .map(|n| {
                        self.times.masked.get(n).is_some_and(|row| {
                            c.dofs
                                .iter()
                                .any(|&d| row.get(geo.dofs[d].joint).copied().unwrap_or(false))
                        })
                    })
                    .collect();
                CycleSolver::new(&frames, c.clone(), (&times, &decoupled), cost, s, tracked)
            })
            .collect();
        let t0 = std::time::Instant::now();
        let parts = solve_parts(&mut solvers, self.held)?;
        let main = merged(
            geo,
            &inputs,
            &frames,
            (&components, parts),
            (cost, s),
            t0.elapsed().as_secs_f64() * 1e3,
        );
        let mut holdout = Vec::new();
        if holdout_all {
            for (c, ch) in tracked.iter().enumerate() {
                let t1 = std::time::Instant::now();
                let parts = solve_parts(&mut solvers, &[c])?;
                let run = merged(
                    geo,
                    &inputs,
                    &frames,
                    (&components, parts),
                    (cost, s),
                    t1.elapsed().as_secs_f64() * 1e3,
                );
                holdout.push(static_opt::HoldoutRun {
                    channel: ch.name.clone(),
                    excitations: run.excitations,
                    report: run.report,
                });
            }
        }
        Ok((main, holdout))
    }
}

/// The result of a whole-cycle solve.
fn finish(
    (cost, s, ms): (Cost, &SoSettings, &MuscleSettings),
    main: CycleSolution,
    holdout: Vec<static_opt::HoldoutRun>,
    tendon: Option<static_opt::TendonIterations>,
) -> (static_opt::SoResult, Vec<ProblemSnapshot>) {
    let result = static_opt::SoResult {
        cost,
        settings: *s,
        muscle_settings: *ms,
        frames: main.frames,
        tendon,
        cycle: Some(main.report),
        excitations: Some(main.excitations),
        holdout,
    };
    (result, main.problems)
}

/// The tracked channel `emg_holdout` names (none for `none` and `all`), refused by name when
/// the trial has no such mapped channel.
fn held_out_channels(s: &SoSettings, tracked: &[TrackedChannel]) -> Result<Vec<usize>> {
    let Some(name) = s.emg_holdout.channel() else {
        return Ok(Vec::new());
    };
    let c = tracked
        .iter()
        .position(|c| c.name.eq_ignore_ascii_case(name))
        .ok_or_else(|| {
            Error::setting(
                "optimization.emg_holdout",
                format!(
                    "'{name}': no EMG channel of this trial maps to the model's muscles by that name (channels: {})",
                    if tracked.is_empty() {
                        "none".to_string()
                    } else {
                        tracked.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ")
                    }
                ),
            )
        })?;
    Ok(vec![c])
}
