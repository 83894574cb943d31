//! Static optimization of the right-leg muscles, frame by frame (thesis §5.4–5.5,
//! method.md §11), solved with clarabel.
//!
//! The right hip (3), knee (1) and ankle (3) drivers are removed and the muscles take
//! their place: Σ_m Ĵ_mᵀ a_m + Φ_Jᵀ λ_J + Φ_Dᵀ λ_D + Φ_Rᵀ r = g − M v̇ − Σ_m J_mᵀ F_PE,m cos α_m,
//! with Ĵ_m = F0 f_L f_V cos α · J_m, 0 ≤ a ≤ 1, the other multipliers free and r optional
//! reserve actuators on the removed driver rows.
//!
//! Because the full Φ_q is square and regular, multiplying by Φ_q⁻ᵀ separates the free
//! multipliers exactly: the problem in (a, r) has seven equality rows,
//! Σ_m μ_{k,m} c_m a_m + r_k = λ_k − Σ_m μ_{k,m} p_m, where μ = Φ_q⁻ᵀ J_mᵀ (∂L_mt/∂θ_k, see
//! [`crate::muscle::geometry`]), λ the determinate multipliers and p_m = F_PE cos α. The
//! free multipliers follow by back-substitution and the full 96-row equations are checked
//! at every frame (`equation_residual_rel`).
//!
//! Costs: SINMF = Σ a² by default, Σ (F_CE/F0)² or the thesis' Σ F_CE² ([`SinmfForces`]; a QP),
//! and CIAMS = Σ (F_CE/PCSA)³ with PCSA = F0/σ (power cones
//! (t, 1, f a) ∈ K_pow(1/3); a second-order-cone form is kept as a cross-check).
//! One clarabel solver per problem shape is built on the first frame and updated in place
//! for the others (same sparsity; presolve off).

use crate::error::{Error, Result};
use crate::muscle::geometry::GeometryFrame;
use crate::muscle::{MuscleGeometry, MuscleSettings, hill};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT, SupportedConeT::*};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Specific muscle tension σ (N/m², Yamaguchi 2001): PCSA = F0/σ.
pub(crate) const SPECIFIC_TENSION_N_PER_M2: f64 = 3.139e5;

/// A cost function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cost {
    /// Sum of squares (thesis Eq. 5.19): of the activations by default, of F/F0 or of the
    /// forces in N ([`SinmfForces`]).
    Sinmf,
    /// Sum of cubed muscle stresses (thesis Eq. 5.20, Crowninshield & Brand 1981).
    Ciams,
}

impl Cost {
    /// File-name key.
    pub fn key(self) -> &'static str {
        match self {
            Cost::Sinmf => "sinmf",
            Cost::Ciams => "ciams",
        }
    }
    /// Unit of the reported objective under these settings.
    pub fn objective_unit(self, s: &SoSettings) -> &'static str {
        match (self, s.sinmf_forces) {
            (Cost::Sinmf, SinmfForces::Absolute) => "N^2",
            (Cost::Sinmf, SinmfForces::Normalised | SinmfForces::Activation | SinmfForces::Volume) => "dimensionless",
            (Cost::Ciams, _) => "MPa^3",
        }
    }
}

pub use crate::settings::{AnkleDofs, CostChoice, CubicCone, EmgHoldout, SinmfForces, SoSettings, SolveMode};

impl CostChoice {
    /// The costs to solve.
    pub fn costs(self) -> Vec<Cost> {
        match self {
            CostChoice::None => vec![],
            CostChoice::Sinmf => vec![Cost::Sinmf],
            CostChoice::Ciams => vec![Cost::Ciams],
            CostChoice::Both => vec![Cost::Sinmf, Cost::Ciams],
        }
    }
}

impl AnkleDofs {
    /// Whether the joint, not the muscles, carries the moment about this DOF.
    pub fn carried_by_joint(self, dof: &str) -> bool {
        self == AnkleDofs::Sagittal && (dof.ends_with("ankle_inversion") || dof.ends_with("ankle_internal_rotation"))
    }
}

/// Outcome of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SoStatus {
    /// The muscles alone (reserves below the threshold) satisfy the equations of motion.
    Solved,
    /// Solved, but some reserve exceeds the threshold.
    SolvedWithReserves,
    /// No activations in [0, 1] satisfy the equations (only without reserves).
    Infeasible,
    /// The solver stopped without a solution or a certificate.
    SolverFailure,
}

impl SoStatus {
    /// CSV / JSON name.
    pub fn key(self) -> &'static str {
        match self {
            SoStatus::Solved => "solved",
            SoStatus::SolvedWithReserves => "solved_with_reserves",
            SoStatus::Infeasible => "infeasible",
            SoStatus::SolverFailure => "solver_failure",
        }
    }
    /// The frame has activations (with or without reserves above the threshold).
    pub fn solved(self) -> bool {
        matches!(self, SoStatus::Solved | SoStatus::SolvedWithReserves)
    }
}

pub use super::report::SolverReport;

/// Result of one frame.
#[derive(Debug, Clone)]
pub struct SoFrame {
    pub status: SoStatus,
    /// clarabel's status.
    pub solver_status: SolverReport,
    pub iterations: u32,
    /// Cost value at the solution (N² or MPa³), NaN without a solution.
    pub objective: f64,
    /// Activations (NaN without a solution).
    pub activations: Vec<f64>,
    /// Fibre force F_CE + F_PE (N).
    pub fibre_force_n: Vec<f64>,
    /// Musculotendon (tendon) force (F_CE + F_PE) cos α (N).
    pub tendon_force_n: Vec<f64>,
    /// Normalised fibre length L_m/L0 the frame was solved with (with compliant tendons
    /// the stretched tendon's; NaN for a slack musculotendon).
    pub fibre_length_norm: Vec<f64>,
    /// Reserve torque per right-leg DOF, positive in the clinical direction (N·m).
    pub reserve_nm: Vec<f64>,
    /// The determinate driver torque per DOF, same sign convention (N·m).
    pub driver_torque_nm: Vec<f64>,
    /// Moment carried by the joint per DOF (non-zero only on DOFs the muscles do not
    /// balance, [`AnkleDofs`]), same sign convention (N·m).
    pub joint_carried_nm: Vec<f64>,
    /// ‖full equations of motion residual‖∞ / ‖g − M v̇‖∞ at the solution.
    pub equation_residual_rel: f64,
    /// Muscles at a ≥ 0.999.
    pub saturated: Vec<usize>,
    /// Infeasible frames: DOFs whose equation the muscles cannot meet, with the torque that
    /// is missing (N·m, clinical sign), from a minimum-reserve restoration solve.
    pub unmet: Vec<(String, f64)>,
    /// All multipliers of the 96 constraint rows with the muscles in place (joint
    /// reactions with muscle forces), when solved.
    pub lambda: Option<DVector<f64>>,
}

impl SoFrame {
    /// Largest reserve as a percentage of the determinate driver torque of its DOF.
    pub fn reserve_max_pct(&self) -> f64 {
        self.reserve_nm
            .iter()
            .zip(&self.driver_torque_nm)
            .map(|(r, t)| 100.0 * r.abs() / t.abs().max(1.0))
            .fold(0.0, f64::max)
    }
}

/// Static optimization over a motion for one cost.
#[derive(Debug, Clone)]
pub struct SoResult {
    pub cost: Cost,
    pub settings: SoSettings,
    pub muscle_settings: MuscleSettings,
    pub frames: Vec<SoFrame>,
    /// The compliant-tendon iterations (None with rigid tendons).
    pub tendon: Option<TendonIterations>,
    /// Whole-cycle solve (`solve = cycle`): how it went.
    pub cycle: Option<super::report::CycleReport>,
    /// Whole-cycle solve: excitation per frame and muscle (activations lag them).
    pub excitations: Option<Vec<Vec<f64>>>,
    /// `emg_holdout = all`: per EMG channel, the excitations of the run that did not track it.
    pub holdout: Vec<HoldoutRun>,
}

/// One leave-one-channel-out run of the EMG-informed mode.
#[derive(Debug, Clone)]
pub struct HoldoutRun {
    pub channel: String,
    pub excitations: Vec<Vec<f64>>,
    pub report: super::report::CycleReport,
}

impl SoResult {
    /// What EMG is compared with: the excitations of a whole-cycle solve, else the activations.
    pub fn emg_signal(&self) -> Vec<Vec<f64>> {
        match &self.excitations {
            Some(e) => e.clone(),
            None => self.frames.iter().map(|f| f.activations.clone()).collect(),
        }
    }
}

impl SoResult {
    /// Frames with a given status.
    pub fn count(&self, s: SoStatus) -> usize {
        self.frames.iter().filter(|f| f.status == s).count()
    }
}

/// Hill quantities of every muscle at one frame.
#[derive(Debug, Clone)]
pub struct HillFrame {
    /// Row scale c_m = F0 f_L f_V (cos α) (N per unit activation).
    pub row_scale_n: Vec<f64>,
    /// f_L f_V (dimensionless).
    pub flv: Vec<f64>,
    /// F0 × scale (N).
    pub f0_n: Vec<f64>,
    /// Passive fibre force F_PE (N).
    pub passive_n: Vec<f64>,
    /// cos α.
    pub cos_alpha: Vec<f64>,
    /// Passive force along the path (N): F_PE cos α (or F_PE without the pennation switch).
    pub passive_path_n: Vec<f64>,
    /// Fibre length / L0.
    pub fibre_length_norm: Vec<f64>,
    /// Muscles whose musculotendon is not longer than their tendon.
    pub slack: Vec<usize>,
    /// Volume F0 L0 relative to the set's mean (the volume-weighted SINMF's weights).
    pub volume_rel: Vec<f64>,
}

/// Each muscle's F0 L0 over the set's mean (PCSA × L0 is its volume up to the specific tension).
fn volume_relative(geo: &MuscleGeometry) -> Vec<f64> {
    let v: Vec<f64> = geo.set.muscles.iter().map(|m| m.f0_n * m.l0_m).collect();
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    v.iter().map(|x| if mean > 0.0 { x / mean } else { 1.0 }).collect()
}

/// Evaluate the Hill model at a frame (rigid tendons).
pub fn hill_frame(geo: &MuscleGeometry, g: &GeometryFrame, s: &MuscleSettings) -> HillFrame {
    hill_frame_stretched(geo, g, s, None)
}

/// Evaluate the Hill model at a frame, each tendon stretched by `stretch[m]` = (ΔL_T m,
/// its rate m/s) when given.
pub(crate) fn hill_frame_stretched(
    geo: &MuscleGeometry,
    g: &GeometryFrame,
    s: &MuscleSettings,
    stretch: Option<&[(f64, f64)]>,
) -> HillFrame {
    let n = geo.set.muscles.len();
    let mut h = HillFrame {
        row_scale_n: vec![0.0; n],
        flv: vec![0.0; n],
        f0_n: vec![0.0; n],
        passive_n: vec![0.0; n],
        cos_alpha: vec![1.0; n],
        passive_path_n: vec![0.0; n],
        fibre_length_norm: vec![f64::NAN; n],
        slack: Vec::new(),
        volume_rel: volume_relative(geo),
    };
    for (m, mu) in geo.set.muscles.iter().enumerate() {
        let f0 = mu.f0_n * s.f0_scale;
        h.f0_n[m] = f0;
        let (dl, dl_dot) = stretch.map_or((0.0, 0.0), |st| st[m]);
        let Some(fib) = hill::fibre(
            g.lmt_m[m] - dl,
            g.lmt_dot_m_per_s[m] - dl_dot,
            mu.l0_m,
            mu.lt_m,
            mu.pennation0_rad,
        ) else {
            h.slack.push(m);
            continue;
        };
        let ln = fib.length_m / mu.l0_m;
        let v_l0 = fib.velocity_m_per_s / mu.l0_m;
        let flv = s.curves.force_length_scaled(ln, s.active_width_scale)
            * s.curves.force_velocity(v_l0, s.max_velocity_l0_per_s);
        let cos = fib.pennation_rad.cos();
        let path_factor = if s.pennation_in_row { cos } else { 1.0 };
        h.flv[m] = flv;
        h.cos_alpha[m] = cos;
        h.fibre_length_norm[m] = ln;
        h.row_scale_n[m] = f0 * flv * path_factor;
        if s.passive {
            h.passive_n[m] = mu.passive_f0_n * s.f0_scale * s.curves.passive(ln);
            h.passive_path_n[m] = h.passive_n[m] * path_factor;
        }
    }
    h
}

/// The reduced problem of one frame: E a + r = τ (rows = DOFs).
#[derive(Debug, Clone)]
pub struct Reduced {
    /// E_{k,m} = μ_{k,m} c_m (N·m per unit activation).
    pub e: DMatrix<f64>,
    /// τ_k = λ_k − Σ_m μ_{k,m} p_m (N·m, driver sign).
    pub tau: DVector<f64>,
}

/// Build the reduced equality of a frame.
pub fn reduced(geo: &MuscleGeometry, g: &GeometryFrame, h: &HillFrame, lambda: &DVector<f64>) -> Reduced {
    let (nd, nm) = (geo.dofs.len(), geo.set.muscles.len());
    let mut e = DMatrix::zeros(nd, nm);
    let mut tau = DVector::zeros(nd);
    for (k, d) in geo.dofs.iter().enumerate() {
        tau[k] = lambda[d.row];
        for m in 0..nm {
            let mu = g.partials[(d.row, m)];
            e[(k, m)] = mu * h.row_scale_n[m];
            tau[k] -= mu * h.passive_path_n[m];
        }
    }
    Reduced { e, tau }
}

/// What a problem minimises.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Objective {
    Cost(Cost),
    /// Minimum reserves (diagnosis of infeasible frames).
    Restoration,
}

/// CSC builder that keeps every pushed entry (also zeros) so the pattern is fixed.
pub(crate) struct Csc {
    m: usize,
    cols: Vec<Vec<(usize, f64)>>,
}

impl Csc {
    pub(crate) fn new(m: usize, n: usize) -> Csc {
        Csc {
            m,
            cols: vec![Vec::new(); n],
        }
    }
    pub(crate) fn push(&mut self, row: usize, col: usize, v: f64) {
        self.cols[col].push((row, v));
    }
    pub(crate) fn build(mut self) -> CscMatrix<f64> {
        let n = self.cols.len();
        let mut colptr = Vec::with_capacity(n + 1);
        let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
        colptr.push(0);
        for c in self.cols.iter_mut() {
            c.sort_by_key(|e| e.0);
            for &(r, v) in c.iter() {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(self.m, n, colptr, rowval, nzval)
    }
}

/// P, q, A, b and the cones of one clarabel problem.
type ProblemData = (
    CscMatrix<f64>,
    Vec<f64>,
    CscMatrix<f64>,
    Vec<f64>,
    Vec<SupportedConeT<f64>>,
);

/// One problem shape with its reusable solver.
struct Problem {
    objective: Objective,
    reserves: bool,
    cone: CubicCone,
    nm: usize,
    nd: usize,
    settings: SoSettings,
    solver: Option<DefaultSolver<f64>>,
}

/// Clarabel's answer.
struct Answer {
    status: SolverStatus,
    x: Vec<f64>,
    iterations: u32,
    /// Solved by the retry with the plain tolerance.
    retried: bool,
}

impl Problem {
    fn new(objective: Objective, reserves: bool, nm: usize, nd: usize, settings: &SoSettings) -> Problem {
        Problem {
            objective,
            reserves,
            cone: settings.cubic_cone,
            nm,
            nd,
            settings: *settings,
            solver: None,
        }
    }
    fn cubic(&self) -> bool {
        self.objective == Objective::Cost(Cost::Ciams)
    }
    fn nr(&self) -> usize {
        if self.reserves { self.nd } else { 0 }
    }
    fn n_var(&self) -> usize {
        let extra = match (self.cubic(), self.cone) {
            (false, _) => 0,
            (true, CubicCone::Power) => self.nm,
            (true, CubicCone::Soc) => 2 * self.nm,
        };
        self.nm + self.nr() + extra
    }

    fn data(&self, red: &Reduced, h: &HillFrame) -> ProblemData {
        let (nm, nd, nr) = (self.nm, self.nd, self.nr());
        let nv = self.n_var();
        let (t0, w0) = (nm + nr, nm + nr + nm);
        let eps = 1e-8;
        // P: diagonal.
        let mut p = Csc::new(nv, nv);
        for m in 0..nm {
            let v = match self.objective {
                Objective::Cost(Cost::Sinmf) => {
                    let k = sinmf_weight(&self.settings, h, m);
                    2.0 * k * k + 2.0 * eps
                }
                _ => 2.0 * eps,
            };
            p.push(m, m, v);
        }
        let w = match self.objective {
            Objective::Restoration => 1.0,
            _ => self.settings.reserve_weight,
        };
        for k in 0..nr {
            p.push(nm + k, nm + k, 2.0 * w);
        }
        let mut q = vec![0.0; nv];
        if self.cubic() {
            for m in 0..nm {
                q[t0 + m] = 1.0;
            }
        }
        // A, b, cones.
        let mut rows = 0;
        let mut a = Vec::<(usize, usize, f64)>::new();
        let mut b = Vec::new();
        let mut cones = Vec::new();
        for k in 0..nd {
            for m in 0..nm {
                a.push((rows + k, m, red.e[(k, m)]));
            }
            if self.reserves {
                a.push((rows + k, nm + k, 1.0));
            }
            b.push(red.tau[k]);
        }
        rows += nd;
        cones.push(ZeroConeT(nd));
        for m in 0..nm {
            a.push((rows + m, m, -1.0));
            b.push(0.0);
        }
        rows += nm;
        for m in 0..nm {
            a.push((rows + m, m, 1.0));
            b.push(1.0);
        }
        rows += nm;
        cones.push(NonnegativeConeT(2 * nm));
        if self.cubic() {
            for m in 0..nm {
                let f = h.flv[m];
                let (t, wv) = (t0 + m, w0 + m);
                match self.cone {
                    CubicCone::Power => {
                        // s = (t, 1, f a) ∈ K_pow(1/3).
                        a.push((rows, t, -1.0));
                        a.push((rows + 2, m, -f));
                        b.extend([0.0, 1.0, 0.0]);
                        rows += 3;
                        cones.push(PowerConeT(1.0 / 3.0));
                    }
                    CubicCone::Soc => {
                        // s = (w + 1, 2y, w − 1): y² ≤ w.
                        a.push((rows, wv, -1.0));
                        a.push((rows + 1, m, -2.0 * f));
                        a.push((rows + 2, wv, -1.0));
                        b.extend([1.0, 0.0, -1.0]);
                        rows += 3;
                        cones.push(SecondOrderConeT(3));
                        // s = (t + y, 2w, t − y): w² ≤ t y.
                        a.push((rows, t, -1.0));
                        a.push((rows, m, -f));
                        a.push((rows + 1, wv, -2.0));
                        a.push((rows + 2, t, -1.0));
                        a.push((rows + 2, m, f));
                        b.extend([0.0, 0.0, 0.0]);
                        rows += 3;
                        cones.push(SecondOrderConeT(3));
                    }
                }
            }
        }
        let mut am = Csc::new(rows, nv);
        for (r, c, v) in a {
            am.push(r, c, v);
        }
        (p.build(), q, am.build(), b, cones)
    }

    fn settings_with(&self, gap_rel: f64) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: self.settings.max_iterations,
            tol_gap_abs: self.settings.tolerance,
            tol_gap_rel: gap_rel,
            tol_feas: self.settings.tolerance,
            ..DefaultSettings::default()
        }
    }

    /// Solve; if clarabel stalls, one retry from scratch with a 10 × looser tolerance.
    fn solve(&mut self, red: &Reduced, h: &HillFrame) -> Result<Answer> {
        let (p, q, a, b, cones) = self.data(red, h);
        let tight = self.settings_with(self.settings.tolerance);
        let solver = match &mut self.solver {
            Some(s) => {
                let upd = s
                    .update_P(&p.nzval)
                    .and_then(|_| s.update_q(&q))
                    .and_then(|_| s.update_A(&a.nzval))
                    .and_then(|_| s.update_b(&b));
                upd.map_err(|e| Error::Numerical(format!("static optimization: clarabel update failed: {e}")))?;
                s
            }
            None => {
                let s = DefaultSolver::new(&p, &q, &a, &b, &cones, tight)
                    .map_err(|e| Error::Numerical(format!("static optimization: clarabel setup failed: {e}")))?;
                self.solver.insert(s)
            }
        };
        solver.solve();
        let mut ans = Answer {
            status: solver.solution.status,
            x: solver.solution.x.clone(),
            iterations: solver.solution.iterations,
            retried: false,
        };
        let done = matches!(
            ans.status,
            SolverStatus::Solved
                | SolverStatus::AlmostSolved
                | SolverStatus::PrimalInfeasible
                | SolverStatus::AlmostPrimalInfeasible
        );
        if !done {
            let plain = self.settings_with(self.settings.tolerance * 10.0);
            let mut s = DefaultSolver::new(&p, &q, &a, &b, &cones, plain)
                .map_err(|e| Error::Numerical(format!("static optimization: clarabel setup failed: {e}")))?;
            s.solve();
            ans = Answer {
                status: s.solution.status,
                x: s.solution.x.clone(),
                iterations: ans.iterations + s.solution.iterations,
                retried: true,
            };
        }
        Ok(ans)
    }
}

/// The static optimization of one cost over every analysed frame.
pub struct StaticOptimizer<'a> {
    geo: &'a MuscleGeometry,
    cost: Cost,
    settings: SoSettings,
    muscle_settings: MuscleSettings,
    main: Problem,
    restoration: Option<Problem>,
    polish: Option<Problem>,
}

/// Per-frame inputs from the determinate inverse dynamics.
pub struct FrameInput<'a> {
    pub geometry: &'a GeometryFrame,
    /// Determinate multipliers λ (Φ_qᵀ λ = g − M v̇).
    pub lambda: &'a DVector<f64>,
    /// g − M v̇.
    pub rhs: &'a DVector<f64>,
    /// Φ_q.
    pub jacobian: &'a DMatrix<f64>,
    /// Tendon stretch and its rate per muscle (compliant tendons), None for rigid ones.
    pub tendon_stretch: Option<&'a [(f64, f64)]>,
}

impl<'a> StaticOptimizer<'a> {
    /// A solver for one cost.
    pub fn new(geo: &'a MuscleGeometry, cost: Cost, s: &SoSettings, ms: &MuscleSettings) -> StaticOptimizer<'a> {
        let (nm, nd) = (geo.set.muscles.len(), geo.dofs.len());
        StaticOptimizer {
            geo,
            cost,
            settings: *s,
            muscle_settings: *ms,
            main: Problem::new(Objective::Cost(cost), s.reserves, nm, nd, s),
            restoration: None,
            polish: None,
        }
    }

    /// Solve one frame.
    pub fn frame(&mut self, input: &FrameInput) -> Result<SoFrame> {
        let geo = self.geo;
        let (nm, nd) = (geo.set.muscles.len(), geo.dofs.len());
        let fp = frame_problem(geo, input, &self.settings, &self.muscle_settings);
        let ans = self.main.solve(&fp.red, &fp.h)?;
        let solved = matches!(ans.status, SolverStatus::Solved | SolverStatus::AlmostSolved);
        let infeasible = matches!(
            ans.status,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
        );
        let mut report = SolverReport {
            status: ans.status,
            retried: ans.retried,
            polished: false,
        };
        if solved {
            let mut a: Vec<f64> = ans.x[..nm].iter().map(|v| v.clamp(0.0, 1.0)).collect();
            let r: Vec<f64> = if self.settings.reserves {
                ans.x[nm..nm + nd].to_vec()
            } else {
                vec![0.0; nd]
            };
            let mut iterations = ans.iterations;
            // Large reserves dominate the objective and leave the muscle sharing below the
            // solver's resolution: re-solve the muscles alone for the load left once the
            // reserves are fixed (same optimum, resolved). Kept only if it solves.
            if r.iter().any(|x| x.abs() > self.settings.reserve_threshold_nm) {
                let mut rest = fp.red.clone();
                for k in 0..nd {
                    rest.tau[k] -= r[k];
                }
                let cost = self.cost;
                let settings = self.settings;
                let p = self
                    .polish
                    .get_or_insert_with(|| Problem::new(Objective::Cost(cost), false, nm, nd, &settings));
                let pa = p.solve(&rest, &fp.h)?;
                if matches!(pa.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                    a = pa.x[..nm].iter().map(|v| v.clamp(0.0, 1.0)).collect();
                    iterations += pa.iterations;
                    report.polished = true;
                }
            }
            return Ok(finished_frame(
                geo,
                input,
                &fp,
                (self.cost, &self.settings),
                (a, r),
                (report, iterations),
            ));
        }
        let mut out = unsolved_frame(geo, &fp, report, ans.iterations);
        if infeasible {
            out.status = SoStatus::Infeasible;
            // Which equations cannot be met: the smallest reserves that make it feasible.
            let rest = self
                .restoration
                .get_or_insert_with(|| Problem::new(Objective::Restoration, true, nm, nd, &self.settings));
            let ra = rest.solve(&fp.red, &fp.h)?;
            if matches!(ra.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                for (k, d) in geo.dofs.iter().enumerate() {
                    let torque = -d.sign * ra.x[nm + k];
                    // Small gaps too: an infeasible frame always names what it cannot meet.
                    if torque.abs() > 1e-3 {
                        out.unmet.push((d.name.clone(), torque));
                    }
                }
            }
        }
        Ok(out)
    }
}

/// A frame's muscle problem: its Hill quantities, its reduced equations (all DOFs, and with
/// the rows of the DOFs the joint carries emptied: 0 = 0, so the pattern stays fixed).
pub(crate) struct FrameProblem {
    pub h: HillFrame,
    pub full: Reduced,
    pub red: Reduced,
    pub carried: Vec<bool>,
    /// The determinate driver torque per DOF, clinical sign (N·m).
    pub driver_torque_nm: Vec<f64>,
}

/// Build a frame's muscle problem.
pub(crate) fn frame_problem(
    geo: &MuscleGeometry,
    input: &FrameInput,
    s: &SoSettings,
    ms: &MuscleSettings,
) -> FrameProblem {
    let h = hill_frame_stretched(geo, input.geometry, ms, input.tendon_stretch);
    let full = reduced(geo, input.geometry, &h, input.lambda);
    let carried: Vec<bool> = geo
        .dofs
        .iter()
        .map(|d| s.ankle_dofs.carried_by_joint(&d.name))
        .collect();
    let mut red = full.clone();
    for (k, _) in carried.iter().enumerate().filter(|(_, c)| **c) {
        red.tau[k] = 0.0;
        red.e.row_mut(k).fill(0.0);
    }
    let driver_torque_nm = geo.dofs.iter().map(|d| -d.sign * input.lambda[d.row]).collect();
    FrameProblem {
        h,
        full,
        red,
        carried,
        driver_torque_nm,
    }
}

/// A frame without a solution (status solver failure until the caller knows better).
pub(crate) fn unsolved_frame(
    geo: &MuscleGeometry,
    fp: &FrameProblem,
    report: SolverReport,
    iterations: u32,
) -> SoFrame {
    let (nm, nd) = (geo.set.muscles.len(), geo.dofs.len());
    SoFrame {
        status: SoStatus::SolverFailure,
        solver_status: report,
        iterations,
        objective: f64::NAN,
        activations: vec![f64::NAN; nm],
        fibre_force_n: vec![f64::NAN; nm],
        tendon_force_n: vec![f64::NAN; nm],
        fibre_length_norm: fp.h.fibre_length_norm.clone(),
        reserve_nm: vec![0.0; nd],
        driver_torque_nm: fp.driver_torque_nm.clone(),
        joint_carried_nm: vec![0.0; nd],
        equation_residual_rel: f64::NAN,
        saturated: Vec::new(),
        unmet: Vec::new(),
        lambda: None,
    }
}

/// A solved frame from its activations `a` and reserves `r` (driver sign): forces, the
/// moments the joint carries, the free multipliers by back-substitution and the residual of
/// the full equations of motion.
pub(crate) fn finished_frame(
    geo: &MuscleGeometry,
    input: &FrameInput,
    fp: &FrameProblem,
    (cost, settings): (Cost, &SoSettings),
    (a, r): (Vec<f64>, Vec<f64>),
    (report, iterations): (SolverReport, u32),
) -> SoFrame {
    let nm = geo.set.muscles.len();
    let h = &fp.h;
    let mut out = unsolved_frame(geo, fp, report, iterations);
    out.reserve_nm = geo.dofs.iter().zip(&r).map(|(d, r)| -d.sign * r).collect();
    for m in 0..nm {
        let active = a[m] * h.f0_n[m] * h.flv[m];
        out.fibre_force_n[m] = active + h.passive_n[m];
        out.tendon_force_n[m] = out.fibre_force_n[m] * h.cos_alpha[m];
        if a[m] >= 0.999 {
            out.saturated.push(m);
        }
    }
    out.objective = objective(cost, settings, &a, h);
    let g = input.geometry;
    let tension: DVector<f64> =
        DVector::from_iterator(nm, (0..nm).map(|m| h.row_scale_n[m] * a[m] + h.passive_path_n[m]));
    let mut lambda = input.lambda - &g.partials * &tension;
    let ea = &fp.full.e * DVector::from_column_slice(&a);
    for (k, d) in geo.dofs.iter().enumerate() {
        let joint = if fp.carried[k] { fp.full.tau[k] - ea[k] } else { 0.0 };
        out.joint_carried_nm[k] = -d.sign * joint;
        lambda[d.row] = r[k] + joint;
    }
    let residual = input.jacobian.tr_mul(&lambda) + g.jacobian.tr_mul(&tension) - input.rhs;
    out.equation_residual_rel = residual.amax() / input.rhs.amax().max(1e-12);
    out.lambda = Some(lambda);
    out.activations = a;
    let needs = out.reserve_nm.iter().any(|r| r.abs() > settings.reserve_threshold_nm);
    out.status = if needs {
        SoStatus::SolvedWithReserves
    } else {
        SoStatus::Solved
    };
    out
}

/// The factor k of muscle m's activation in the solver's SINMF term (k a)²: F0 f_LV / F_ref
/// for the absolute forces (F_ref only for conditioning), f_LV for the normalised ones.
pub(crate) fn sinmf_weight(s: &SoSettings, h: &HillFrame, m: usize) -> f64 {
    match s.sinmf_forces {
        SinmfForces::Absolute => h.f0_n[m] * h.flv[m] / s.reference_force_n,
        SinmfForces::Normalised => h.flv[m],
        SinmfForces::Activation => 1.0,
        SinmfForces::Volume => h.volume_rel[m].sqrt(),
    }
}

/// Cost value in physical units: SINMF Σ a² or Σ (F_CE/F0)² (dimensionless) or Σ F_CE² (N²);
/// CIAMS Σ (F_CE/PCSA)³ (MPa³).
pub fn objective(cost: Cost, s: &SoSettings, a: &[f64], h: &HillFrame) -> f64 {
    match cost {
        Cost::Sinmf => a
            .iter()
            .enumerate()
            .map(|(m, a)| match s.sinmf_forces {
                SinmfForces::Absolute => (a * h.f0_n[m] * h.flv[m]).powi(2),
                SinmfForces::Normalised => (a * h.flv[m]).powi(2),
                SinmfForces::Activation => a * a,
                SinmfForces::Volume => h.volume_rel[m] * a * a,
            })
            .sum(),
        Cost::Ciams => {
            let sigma_mpa = SPECIFIC_TENSION_N_PER_M2 * 1e-6;
            a.iter()
                .enumerate()
                .map(|(m, a)| (sigma_mpa * a * h.flv[m]).powi(3))
                .sum()
        }
    }
}

/// Frame inputs of a motion's frame `n`.
pub fn input<'a>(
    geo: &'a MuscleGeometry,
    motion: &'a crate::kinematics::Motion,
    dynamics: &'a crate::dynamics::inverse::Dynamics,
    n: usize,
) -> FrameInput<'a> {
    FrameInput {
        geometry: &geo.frames[n],
        lambda: &dynamics.frames[n].lambda,
        rhs: &dynamics.frames[n].rhs,
        jacobian: &motion.solutions[n].jacobian,
        tendon_stretch: None,
    }
}

/// Most frame-by-frame passes of the compliant-tendon fixed point.
pub const TENDON_PASSES: usize = 30;

/// Static optimization of every frame for one cost.
pub fn solve(
    geo: &MuscleGeometry,
    motion: &crate::kinematics::Motion,
    dynamics: &crate::dynamics::inverse::Dynamics,
    cost: Cost,
    s: &SoSettings,
    ms: &MuscleSettings,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<SoResult> {
    s.validate()?;
    ms.validate()?;
    let mut opt = StaticOptimizer::new(geo, cost, s, ms);
    let n_frames = geo.frames.len();
    let passes_max = if ms.tendon == hill::Tendon::Compliant {
        TENDON_PASSES
    } else {
        1
    };
    let mut stretch: Option<Vec<Vec<(f64, f64)>>> = None;
    let mut frames: Vec<SoFrame> = Vec::new();
    let mut tendon = TendonIterations::default();
    // Under-relaxed per tendon (the stretch rate can feed back into f_V).
    let mut relax = Relaxation::default();
    for pass in 0..passes_max {
        let mut solved = Vec::with_capacity(n_frames);
        for n in 0..n_frames {
            if !progress(pass * n_frames + n, passes_max * n_frames) {
                return Err(Error::Cancelled);
            }
            let mut inp = input(geo, motion, dynamics, n);
            inp.tendon_stretch = stretch.as_ref().map(|st| st[n].as_slice());
            solved.push(opt.frame(&inp)?);
        }
        let change = if frames.is_empty() {
            f64::INFINITY
        } else {
            largest_force_change_f0(geo, ms, &frames, &solved)
        };
        frames = solved;
        relax.changed(change);
        tendon.passes = pass + 1;
        tendon.largest_change_f0 = change;
        tendon.largest_residual_f0 = stretch
            .as_deref()
            .map(|st| equilibrium_residual_f0(geo, ms, &frames, st));
        if passes_max == 1 {
            break;
        }
        if change < 0.01 {
            tendon.converged = true;
            break;
        }
        // Next stretches from these forces, part of the way from the previous ones.
        let target = tendon_stretches(geo, ms, &motion.times, &frames);
        stretch = Some(match stretch {
            None => target,
            Some(old) => relax.step(&old, &target),
        });
    }
    Ok(SoResult {
        cost,
        settings: *s,
        muscle_settings: *ms,
        frames,
        tendon: (ms.tendon == hill::Tendon::Compliant).then_some(tendon),
        cycle: None,
        excitations: None,
        holdout: Vec::new(),
    })
}

/// Under-relaxation of the compliant-tendon fixed point: each pass moves a tendon's stretch
/// (and its rate) a factor of the way to the stretch of the new forces. The factor is a
/// global one — ½, halved (down to 0.05) after a pass that changed the forces more than the
/// one before — times a factor per frame and muscle, which halves (down to 0.02) when that
/// tendon's step turns back (it overshot: a long tendon on a short fibre, whose stretch
/// changes its own force, as the tensor fasciae latae's) and grows back by a quarter, up to
/// 1, while its steps keep their direction. The global factor alone had to shrink for the
/// worst tendon and then stalled the others (the volume-weighted cost's loaded tensor fasciae
/// latae on the Rajagopal trial: still 1.7 % of F0 after 20 passes).
#[derive(Debug, Clone)]
pub(crate) struct Relaxation {
    global: f64,
    previous_change: f64,
    local: Vec<Vec<f64>>,
    last_step: Vec<Vec<f64>>,
}

impl Default for Relaxation {
    fn default() -> Self {
        Relaxation {
            global: 0.5,
            previous_change: f64::INFINITY,
            local: Vec::new(),
            last_step: Vec::new(),
        }
    }
}

impl Relaxation {
    /// A pass changed the tendon forces by `change` (F0).
    pub(crate) fn changed(&mut self, change: f64) {
        if change > self.previous_change {
            self.global = (0.5 * self.global).max(0.05);
        }
        self.previous_change = change;
    }

    /// The stretches part of the way from `old` toward `target`; the step is remembered.
    pub(crate) fn step(&mut self, old: &[Vec<(f64, f64)>], target: &[Vec<(f64, f64)>]) -> Vec<Vec<(f64, f64)>> {
        if self.local.len() != old.len() {
            self.local = old.iter().map(|o| vec![1.0; o.len()]).collect();
            self.last_step = old.iter().map(|o| vec![0.0; o.len()]).collect();
        }
        let mut out = Vec::with_capacity(old.len());
        for (n, (o, t)) in old.iter().zip(target).enumerate() {
            let mut row = Vec::with_capacity(o.len());
            for (m, (a, b)) in o.iter().zip(t).enumerate() {
                let d = b.0 - a.0;
                let local = &mut self.local[n][m];
                *local = if d * self.last_step[n][m] < 0.0 {
                    (0.5 * *local).max(0.04)
                } else {
                    (1.25 * *local).min(1.0)
                };
                self.last_step[n][m] = d;
                let r = self.global * *local;
                row.push((a.0 + r * d, a.1 + r * (b.1 - a.1)));
            }
            out.push(row);
        }
        out
    }
}

/// How the compliant-tendon fixed point went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TendonIterations {
    /// Passes over the cycle (the first with rigid tendons).
    pub passes: usize,
    /// The last pass changed no tendon force by 1 % of its F0 or more (at most [`TENDON_PASSES`];
    /// each pass moves each tendon's stretch at most half-way to the new forces', less after
    /// it overshot or after a pass that changed more than the one before — the fixed point is
    /// only marginally contractive for SINMF: [`Relaxation`]).
    pub converged: bool,
    /// The last pass's largest tendon-force change, in F0 of that muscle.
    pub largest_change_f0: f64,
    /// The last pass's largest |F_T − F0 f_T(ΔL_T / L_T)| / F0: how far a reported tendon force
    /// is from the force its tendon carries at the stretch its fibre was computed with (none
    /// for the rigid first pass). The pass-to-pass change above is what `converged` judges;
    /// this is what it leaves: the stretches are smoothed over 5 frames and under-relaxed, so
    /// a settled iteration can still be this far from the fibre–tendon equilibrium.
    pub largest_residual_f0: Option<f64>,
}

/// Largest |F_T − F0 f_T(ΔL_T / L_T)| / F0 over frames and muscles, `stretch` the tendon
/// stretches (m, m/s) the frames were solved with: see [`TendonIterations::largest_residual_f0`].
pub(crate) fn equilibrium_residual_f0(
    geo: &MuscleGeometry,
    ms: &MuscleSettings,
    frames: &[SoFrame],
    stretch: &[Vec<(f64, f64)>],
) -> f64 {
    let mut worst: f64 = 0.0;
    for (f, st) in frames.iter().zip(stretch) {
        for ((mu, force), (dl, _)) in geo.set.muscles.iter().zip(&f.tendon_force_n).zip(st) {
            let f0 = mu.f0_n * ms.f0_scale;
            let carried = hill::tendon_force_norm(dl / mu.lt_m, ms.tendon_strain_at_f0);
            worst = worst.max((force / f0 - carried).abs());
        }
    }
    worst
}

/// Largest |ΔF_T| / F0 over frames and muscles between two passes.
pub(crate) fn largest_force_change_f0(geo: &MuscleGeometry, ms: &MuscleSettings, a: &[SoFrame], b: &[SoFrame]) -> f64 {
    let mut worst: f64 = 0.0;
    for (fa, fb) in a.iter().zip(b) {
        for (m, mu) in geo.set.muscles.iter().enumerate() {
            let f0 = mu.f0_n * ms.f0_scale;
            worst = worst.max((fa.tendon_force_n[m] - fb.tendon_force_n[m]).abs() / f0);
        }
    }
    worst
}

/// Tendon stretch L_T ε(F_T/F0) per frame and muscle from a pass's tendon forces, smoothed
/// over 5 frames (triangular weights: a frame-to-frame zig-zag of the forces is invisible to
/// a central difference and would not be damped), and its rate by central differences in
/// time (one-sided at the ends).
pub(crate) fn tendon_stretches(
    geo: &MuscleGeometry,
    ms: &MuscleSettings,
    times: &[f64],
    frames: &[SoFrame],
) -> Vec<Vec<(f64, f64)>> {
    let n = frames.len();
    let dl: Vec<Vec<f64>> = frames
        .iter()
        .map(|f| {
            geo.set
                .muscles
                .iter()
                .enumerate()
                .map(|(m, mu)| {
                    let f0 = mu.f0_n * ms.f0_scale;
                    mu.lt_m * hill::tendon_strain(f.tendon_force_n[m] / f0, ms.tendon_strain_at_f0)
                })
                .collect()
        })
        .collect();
    let weights = [1.0, 2.0, 3.0, 2.0, 1.0];
    let dl: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            (0..geo.set.muscles.len())
                .map(|m| {
                    let (mut sum, mut w) = (0.0, 0.0);
                    for (j, wj) in weights.iter().enumerate() {
                        let i = k as isize + j as isize - 2;
                        if i >= 0 && (i as usize) < n {
                            sum += wj * dl[i as usize][m];
                            w += wj;
                        }
                    }
                    sum / w
                })
                .collect()
        })
        .collect();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            let dt = times[b] - times[a];
            (0..geo.set.muscles.len())
                .map(|m| {
                    let rate = if b > a && dt > 0.0 {
                        (dl[b][m] - dl[a][m]) / dt
                    } else {
                        0.0
                    };
                    (dl[k][m], rate)
                })
                .collect()
        })
        .collect()
}
