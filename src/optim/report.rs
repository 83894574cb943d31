//! What the solves report: clarabel's outcome of a frame ([`SolverReport`]) and of a
//! whole-cycle solve ([`CycleReport`], report.json `so.<cost>.cycle`), apart from the solvers
//! so that every result can carry them.

use clarabel::solver::SolverStatus;
use serde::Serialize;

/// What clarabel said about a frame: its status, whether the frame needed the retry with
/// looser settings, and whether the muscle sharing was re-solved ("polished") once large
/// reserves were fixed. Written as before: e.g. "Solved", "AlmostSolved (retry) + polished".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SolverReport {
    pub status: SolverStatus,
    pub retried: bool,
    pub polished: bool,
}

impl SolverReport {
    /// Solved only to clarabel's reduced accuracy.
    pub fn is_almost(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::AlmostSolved | SolverStatus::AlmostPrimalInfeasible | SolverStatus::AlmostDualInfeasible
        )
    }
}

impl std::fmt::Display for SolverReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.status)?;
        if self.retried {
            f.write_str(" (retry)")?;
        }
        if self.polished {
            f.write_str(" + polished")?;
        }
        Ok(())
    }
}

impl Serialize for SolverReport {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// The KKT conditions at clarabel's answer, each relative to the size of its terms.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct KktResidual {
    /// ‖P x + q + Aᵀ z‖∞ / (1 + max(‖P x‖∞, ‖q‖∞, ‖Aᵀ z‖∞)).
    pub stationarity_rel: f64,
    /// ‖A x + s − b‖∞ / (1 + max(‖A x‖∞, ‖b‖∞)).
    pub primal_rel: f64,
    /// |sᵀ z| / (1 + |xᵀ P x| + |qᵀ x|).
    pub complementarity_rel: f64,
}

/// How a cycle solve went (report.json `so.<cost>.cycle`).
#[derive(Debug, Clone, Serialize)]
pub struct CycleReport {
    pub frames: usize,
    /// Independent problems solved side by side (one per leg).
    pub components: usize,
    pub intervals: usize,
    /// The ends are tied in every component (a stride with `periodic` on, and no leg left
    /// free: see [`super::cycle::Ends::free_joints`]).
    pub periodic: bool,
    /// The legs whose ends are tied ("right", "left").
    pub periodic_legs: Vec<String>,
    /// Frames solved on their own, without activation dynamics to their neighbours, because
    /// their leg's kinetics are masked there (summed over the legs; see `cycle::Ends::masked`).
    pub decoupled_frames: usize,
    pub activation_time_constant_s: f64,
    pub deactivation_time_constant_s: f64,
    pub variables: usize,
    pub constraints: usize,
    pub solver_status: SolverReport,
    pub iterations: u32,
    pub kkt: KktResidual,
    /// Solves of the EMG-informed problem (1 without EMG).
    pub passes: usize,
    /// The passes met a stopping rule (no rate sign changed, the activations or the cost
    /// settled); false when they stopped at `cycle::TRACKING_PASSES`. True with one pass.
    pub settled: bool,
    /// Rate signs that changed after the last pass (0: settled).
    pub sign_changes_last_pass: usize,
    /// Largest activation change between the last two passes (0 with one pass).
    pub activation_change_last_pass: f64,
    /// A pass after the first that clarabel did not solve (its status), although an earlier
    /// pass solved the same constraints (only the cost's rate signs change between passes):
    /// the last solved pass is reported, unsettled. None when every pass solved.
    pub failed_pass: Option<SolverReport>,
    /// Per tracked channel: its scale s_c (excitation per unit normalised envelope).
    pub emg_scales: Vec<(String, f64)>,
    /// Channels whose tracking this solution did not see.
    pub held_out: Vec<String>,
    pub solve_ms: f64,
}
