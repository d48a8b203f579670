//! The association graph of the 16 variables, from the quadrotor equations.
//!
//! Section 3.1 of the paper builds the graph from the quadrotor's kinematic
//! and dynamic model: two variables are joined wherever an equation ties
//! them, and every node has a self-loop. We join the variable an equation
//! *computes* (its left-hand side) to each measured variable it *depends on*
//! (its right-hand side), not the right-hand-side variables among themselves
//! (the four motors appear together in U4, but no equation ties one motor's
//! command to another's).
//!
//! Equation numbers follow the paper (10: rotation R_EB; 11: F_i = K_T·Ω_i²,
//! M_i = K_M·Ω_i²; 14–17: U1..U4; 18–20: moment balance in p, q, r; 21: body
//! rates from Euler-angle rates; 22: its small-angle form; 23–25: φ̈, θ̈, ψ̈;
//! 26: translational dynamics). Each edge keeps the formula that justifies
//! it, so the numbering is never the only evidence. Where we read the paper
//! rather than copy it, it is said at the edge:
//!
//! - The paper's eqs. 14–15 write U1 = F4 − F3 and U2 = F2 − F1 (a "+"
//!   labelling), but its vehicle is an X quadrotor (and ArduPilot's quad-X
//!   mixer gives every motor a roll, a pitch and a yaw arm), so U1, U2 and
//!   U3 each depend on all four motors: every angular acceleration is joined
//!   to c1..c4.
//! - Rate—angle edges come from the exact kinematics (eq. 21), which ties
//!   each body rate to all three angles; the small-angle form (eq. 22) would
//!   keep only p—φ, q—θ, r—ψ, a subset.
//! - a_x, a_y, a_z are taken, as the paper does, as the accelerations of
//!   eq. 26 (thrust rotated by R_EB), so a_z does not depend on yaw.
//!
//! The STDGCN-non-A ablation (section 5.2) keeps only the self-loops: Â = I.

use std::fmt::Write as _;

use nalgebra::SMatrix;

use crate::variables::{Var, N_VARS};

/// A square matrix over the nodes.
pub type NodeMatrix = SMatrix<f64, N_VARS, N_VARS>;

/// One undirected edge between two distinct variables, with why it exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    /// Lower node index of the two.
    pub a: Var,
    /// Higher node index of the two.
    pub b: Var,
    /// The paper's equation number(s), e.g. "26" or "18, 23".
    pub equation: &'static str,
    /// The term that ties them.
    pub reason: &'static str,
}

/// The association graph: edges between distinct nodes, plus an implicit
/// self-loop on every node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AssociationGraph {
    edges: Vec<Edge>,
}

const MOTORS: [Var; 4] = [Var::C1, Var::C2, Var::C3, Var::C4];

impl AssociationGraph {
    /// The graph derived from the quadrotor equations (the paper's STDGCN).
    pub fn quadrotor() -> Self {
        use Var::*;
        let mut g = Builder::default();

        // Translational dynamics (eq. 26): thrust U4 = Σ K_T·Ω_i² (eqs. 11, 17),
        // rotated into the earth frame by R_EB (eq. 10).
        const AX_U4: &str =
            "m·ẍ = U4·(cψ·sθ·cφ + sψ·sφ): thrust U4 = ΣK_T·Ω_i² (eqs. 11, 17) needs every motor";
        const AY_U4: &str =
            "m·ÿ = U4·(sψ·sθ·cφ − cψ·sφ): thrust U4 = ΣK_T·Ω_i² (eqs. 11, 17) needs every motor";
        const AZ_U4: &str =
            "m·z̈ = U4·cφ·cθ − m·g: thrust U4 = ΣK_T·Ω_i² (eqs. 11, 17) needs every motor";
        for m in MOTORS {
            g.tie(Ax, m, "26", AX_U4);
            g.tie(Ay, m, "26", AY_U4);
            g.tie(Az, m, "26", AZ_U4);
        }
        const AX_R: &str = "m·ẍ = U4·(cψ·sθ·cφ + sψ·sφ): the thrust is rotated by R_EB (eq. 10)";
        const AY_R: &str = "m·ÿ = U4·(sψ·sθ·cφ − cψ·sφ): the thrust is rotated by R_EB (eq. 10)";
        const AZ_R: &str = "m·z̈ = U4·cφ·cθ − m·g: the vertical share of thrust (no ψ)";
        for angle in [Roll, Pitch, Yaw] {
            g.tie(Ax, angle, "26", AX_R);
            g.tie(Ay, angle, "26", AY_R);
        }
        g.tie(Az, Roll, "26", AZ_R);
        g.tie(Az, Pitch, "26", AZ_R);

        // Rotational dynamics (eqs. 23–25, from the moment balance 18–20).
        const ROLL_U1: &str = "φ̈ = (U1·L + (I_y − I_z)·θ̇·ψ̇)/I_x: roll torque U1 from the rotor lifts; on an X frame every motor has a roll arm";
        const PITCH_U2: &str = "θ̈ = (U2·L + (I_z − I_x)·φ̇·ψ̇)/I_y: pitch torque U2 from the rotor lifts; on an X frame every motor has a pitch arm";
        const YAW_U3: &str = "ψ̈ = (U3·L + (I_x − I_y)·φ̇·θ̇)/I_z: yaw torque U3 = K_M·(Ω1² + Ω2² − Ω3² − Ω4²) (eqs. 11, 16)";
        for m in MOTORS {
            g.tie(RollAcc, m, "14, 23", ROLL_U1);
            g.tie(PitchAcc, m, "15, 24", PITCH_U2);
            g.tie(YawAcc, m, "16, 25", YAW_U3);
        }
        const ROLL_QR: &str =
            "φ̈ = (U1·L + (I_y − I_z)·θ̇·ψ̇)/I_x: gyroscopic coupling of the pitch and yaw rates";
        const PITCH_PR: &str =
            "θ̈ = (U2·L + (I_z − I_x)·φ̇·ψ̇)/I_y: gyroscopic coupling of the roll and yaw rates";
        const YAW_PQ: &str =
            "ψ̈ = (U3·L + (I_x − I_y)·φ̇·θ̇)/I_z: gyroscopic coupling of the roll and pitch rates";
        g.tie(RollAcc, PitchRate, "18, 23", ROLL_QR);
        g.tie(RollAcc, YawRate, "18, 23", ROLL_QR);
        g.tie(PitchAcc, RollRate, "19, 24", PITCH_PR);
        g.tie(PitchAcc, YawRate, "19, 24", PITCH_PR);
        g.tie(YawAcc, RollRate, "20, 25", YAW_PQ);
        g.tie(YawAcc, PitchRate, "20, 25", YAW_PQ);

        // An angular acceleration is its rate's derivative (eqs. 18–20 are
        // written in ṗ, q̇, ṙ; uavdiag derives them by backward difference).
        g.tie(
            RollAcc,
            RollRate,
            "18",
            "I_x·ṗ = U1·L + (I_y − I_z)·q·r: roll_acc is ṗ = dp/dt",
        );
        g.tie(
            PitchAcc,
            PitchRate,
            "19",
            "I_y·q̇ = U2·L + (I_z − I_x)·p·r: pitch_acc is q̇ = dq/dt",
        );
        g.tie(
            YawAcc,
            YawRate,
            "20",
            "I_z·ṙ = U3·L + (I_x − I_y)·p·q: yaw_acc is ṙ = dr/dt",
        );

        // Kinematics (eq. 21): body rates from the Euler angles and their rates.
        const P: &str = "p = φ̇ − sθ·ψ̇";
        const Q: &str = "q = cφ·θ̇ + sφ·cθ·ψ̇";
        const R: &str = "r = −sφ·θ̇ + cφ·cθ·ψ̇";
        for angle in [Roll, Pitch, Yaw] {
            g.tie(RollRate, angle, "21", P);
            g.tie(PitchRate, angle, "21", Q);
            g.tie(YawRate, angle, "21", R);
        }
        g.build()
    }

    /// Self-loops only (the STDGCN-non-A ablation): Â = I.
    pub fn self_loops_only() -> Self {
        AssociationGraph { edges: Vec::new() }
    }

    /// The graph a model uses: the quadrotor graph, or self-loops only.
    pub fn for_model(use_graph: bool) -> Self {
        if use_graph {
            Self::quadrotor()
        } else {
            Self::self_loops_only()
        }
    }

    /// Edges between distinct nodes, sorted by (a, b) node index.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Whether `x` and `y` are joined (every node is joined to itself).
    pub fn connected(&self, x: Var, y: Var) -> bool {
        x == y
            || self
                .edges
                .iter()
                .any(|e| (e.a, e.b) == (x.min(y), x.max(y)))
    }

    /// A: symmetric 0/1 adjacency between distinct nodes (zero diagonal).
    pub fn adjacency(&self) -> NodeMatrix {
        let mut a = NodeMatrix::zeros();
        for e in &self.edges {
            a[(e.a.index(), e.b.index())] = 1.0;
            a[(e.b.index(), e.a.index())] = 1.0;
        }
        a
    }

    /// A + I: the adjacency with a self-loop on every node (the paper's Figure 5).
    pub fn adjacency_with_self_loops(&self) -> NodeMatrix {
        self.adjacency() + NodeMatrix::identity()
    }

    /// Degrees of A + I (row sums, self-loop included): the diagonal of D.
    pub fn degrees(&self) -> [usize; N_VARS] {
        let a = self.adjacency_with_self_loops();
        std::array::from_fn(|i| a.row(i).sum().round() as usize)
    }

    /// Â = D^-1/2 (A + I) D^-1/2, the one-hop propagation of the graph convolution.
    pub fn normalized(&self) -> NodeMatrix {
        let d = self.degrees();
        let s: [f64; N_VARS] = std::array::from_fn(|i| 1.0 / (d[i] as f64).sqrt());
        let mut m = self.adjacency_with_self_loops();
        for i in 0..N_VARS {
            for j in 0..N_VARS {
                m[(i, j)] *= s[i] * s[j];
            }
        }
        m
    }

    /// Stable text form of the edge list (what weights files record):
    /// `a-b` pairs of variable names, lower node index first, sorted, separated
    /// by single spaces. Self-loops are implicit; self-loops only is "".
    pub fn to_text(&self) -> String {
        self.edges
            .iter()
            .map(|e| format!("{}-{}", e.a.name(), e.b.name()))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// Human-readable report: the adjacency A + I, the degrees and the edges
    /// with their reasons (the paper's Figures 4 and 5, in text).
    pub fn report(&self) -> String {
        let mut out = String::new();
        let a = self.adjacency_with_self_loops();
        let d = self.degrees();
        let _ = writeln!(
            out,
            "Association graph: {} nodes, {} edges + {} self-loops",
            N_VARS,
            self.edges.len(),
            N_VARS
        );
        let _ = writeln!(out, "\nAdjacency A + I (columns in row order), degree D:");
        let _ = write!(out, "{:>14}", "");
        for v in Var::ALL {
            let _ = write!(out, "{:>3}", v.index());
        }
        let _ = writeln!(out, "{:>5}", "D");
        for i in Var::ALL {
            let _ = write!(out, "{:>2} {:<11}", i.index(), i.name());
            for j in Var::ALL {
                let c = if a[(i.index(), j.index())] > 0.0 {
                    "1"
                } else {
                    "."
                };
                let _ = write!(out, "{c:>3}");
            }
            let _ = writeln!(out, "{:>5}", d[i.index()]);
        }
        let _ = writeln!(out, "\nEdges (eq. = the paper's equation numbers):");
        for e in &self.edges {
            let _ = writeln!(
                out,
                "  {:>10} — {:<10} eq. {:<7} {}",
                e.a.name(),
                e.b.name(),
                e.equation,
                e.reason
            );
        }
        let _ = writeln!(out, "\nText form: {}", self.to_text());
        out
    }
}

#[derive(Default)]
struct Builder {
    edges: Vec<Edge>,
}

impl Builder {
    /// Join `x` and `y`; a pair is listed once (by its first reason).
    fn tie(&mut self, x: Var, y: Var, equation: &'static str, reason: &'static str) {
        assert_ne!(x, y, "self-loops are implicit");
        let (a, b) = (x.min(y), x.max(y));
        if !self.edges.iter().any(|e| (e.a, e.b) == (a, b)) {
            self.edges.push(Edge {
                a,
                b,
                equation,
                reason,
            });
        }
    }

    fn build(mut self) -> AssociationGraph {
        self.edges.sort_by_key(|e| (e.a, e.b));
        AssociationGraph { edges: self.edges }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Var::*;

    #[test]
    fn adjacency_is_symmetric_with_zero_diagonal_and_self_loops_added() {
        let g = AssociationGraph::quadrotor();
        let a = g.adjacency();
        assert_eq!(a, a.transpose());
        for i in 0..N_VARS {
            assert_eq!(a[(i, i)], 0.0);
            assert_eq!(g.adjacency_with_self_loops()[(i, i)], 1.0);
        }
        assert!(g.edges().iter().all(|e| e.a < e.b));
        assert_eq!(a.sum(), 2.0 * g.edges().len() as f64);
    }

    #[test]
    fn edges_the_equations_give_are_present() {
        let g = AssociationGraph::quadrotor();
        for m in MOTORS {
            for v in [Ax, Ay, Az, RollAcc, PitchAcc, YawAcc] {
                assert!(g.connected(v, m), "{v}—{m}");
            }
        }
        for v in [Ax, Ay] {
            for angle in [Roll, Pitch, Yaw] {
                assert!(g.connected(v, angle), "{v}—{angle}");
            }
        }
        assert!(g.connected(Az, Roll) && g.connected(Az, Pitch));
        assert!(g.connected(RollAcc, PitchRate) && g.connected(RollAcc, YawRate));
        assert!(g.connected(PitchAcc, RollRate) && g.connected(PitchAcc, YawRate));
        assert!(g.connected(YawAcc, RollRate) && g.connected(YawAcc, PitchRate));
        for (acc, rate) in [
            (RollAcc, RollRate),
            (PitchAcc, PitchRate),
            (YawAcc, YawRate),
        ] {
            assert!(g.connected(acc, rate));
        }
        for rate in [RollRate, PitchRate, YawRate] {
            for angle in [Roll, Pitch, Yaw] {
                assert!(g.connected(rate, angle), "{rate}—{angle}");
            }
        }
        // Symmetric lookup.
        assert!(g.connected(C3, Ax) && g.connected(Ax, C3));
    }

    #[test]
    fn edges_no_equation_gives_are_absent() {
        let g = AssociationGraph::quadrotor();
        // a_z = U4·cφ·cθ/m − g has no yaw.
        assert!(!g.connected(Az, Yaw));
        // No equation ties two motors, two angles, two rates or two accelerometer axes.
        for group in [
            &MOTORS[..],
            &[Roll, Pitch, Yaw],
            &[RollRate, PitchRate, YawRate],
            &[Ax, Ay, Az],
            &[RollAcc, PitchAcc, YawAcc],
        ] {
            for &x in group {
                for &y in group {
                    assert_eq!(g.connected(x, y), x == y, "{x}—{y}");
                }
            }
        }
        // Motors act on the body rates only through the accelerations.
        for m in MOTORS {
            for v in [Roll, Pitch, Yaw, RollRate, PitchRate, YawRate] {
                assert!(!g.connected(m, v), "{m}—{v}");
            }
        }
        // Linear and angular accelerations are not tied directly.
        for v in [Ax, Ay, Az] {
            for w in [RollAcc, PitchAcc, YawAcc, RollRate, PitchRate, YawRate] {
                assert!(!g.connected(v, w), "{v}—{w}");
            }
        }
    }

    #[test]
    fn degrees_count_the_self_loop() {
        let g = AssociationGraph::quadrotor();
        let d = g.degrees();
        assert_eq!(g.edges().len(), 50);
        assert_eq!(d.iter().sum::<usize>(), 2 * 50 + N_VARS);
        assert_eq!(d[C1.index()], 7); // ax, ay, az, 3 angular accelerations, itself
        assert_eq!(d[Yaw.index()], 6); // ax, ay, p, q, r, itself
        assert_eq!(d[RollAcc.index()], 8); // c1..c4, p, q, r, itself
        assert_eq!(d[Az.index()], 7); // c1..c4, roll, pitch, itself
        assert_eq!(AssociationGraph::self_loops_only().degrees(), [1; N_VARS]);
    }

    #[test]
    fn normalized_rows_follow_the_degrees() {
        let g = AssociationGraph::quadrotor();
        let n = g.normalized();
        let d = g.degrees();
        assert!((n - n.transpose()).abs().max() < 1e-15);
        for i in 0..N_VARS {
            for j in 0..N_VARS {
                let want = if g.connected(Var::ALL[i], Var::ALL[j]) {
                    1.0 / ((d[i] * d[j]) as f64).sqrt()
                } else {
                    0.0
                };
                assert!((n[(i, j)] - want).abs() < 1e-15, "Â[{i},{j}]");
            }
            // Row i against sqrt(d): Σ_j Â_ij·√d_j = √d_i (√d is the
            // eigenvector of eigenvalue 1 of the normalised adjacency).
            let s: f64 = (0..N_VARS).map(|j| n[(i, j)] * (d[j] as f64).sqrt()).sum();
            assert!((s - (d[i] as f64).sqrt()).abs() < 1e-12, "row {i}");
        }
        assert_eq!(
            AssociationGraph::self_loops_only().normalized(),
            NodeMatrix::identity()
        );
    }

    #[test]
    fn text_form_is_sorted_and_stable() {
        let g = AssociationGraph::quadrotor();
        let text = g.to_text();
        let pairs: Vec<&str> = text.split(' ').collect();
        assert_eq!(pairs.len(), 50);
        assert_eq!(pairs[0], "c1-roll_acc");
        assert!(pairs.contains(&"roll-ax") && pairs.contains(&"yaw_rate-yaw_acc"));
        assert_eq!(text, AssociationGraph::quadrotor().to_text());
        assert_eq!(AssociationGraph::self_loops_only().to_text(), "");
    }

    #[test]
    fn every_edge_has_a_reason_and_the_report_shows_them() {
        let g = AssociationGraph::quadrotor();
        assert!(g
            .edges()
            .iter()
            .all(|e| !e.reason.is_empty() && !e.equation.is_empty()));
        let r = g.report();
        assert!(r.contains("50 edges") && r.contains("eq. 26") && r.contains("p = φ̇ − sθ·ψ̇"));
    }
}
