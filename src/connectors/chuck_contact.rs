//! Node-to-surface contact of the core bit's connecting end in the chuck (dissertation
//! 5.2.3.2-5.2.3.3): the law of one node pair and the parameters of the whole set.
//!
//! A pair joins a retained node of the core bit (body B) to the point of the chuck's retained
//! surface nearest to it (body A, interpolated from the surface nodes; see
//! `system::model` for the pairing). With the relative displacement `du = u_node - u_surface`
//! \[m\] (3-vector, system axes), the pair is a [`NodeSurfaceContact`] on the plane through the
//! surface point with the surface normal `n` (fixed at the reference configuration: the
//! relative rotations inside the clearance are milliradians), gap `g = g0 + n . du`:
//! penalty `k_normal`, optional smooth onset, damping `c_normal`, regularized Coulomb friction
//! `mu` with stick stiffness `k_stick` and a committed anchor (return map, consistent tangent).
//!
//! *Seat pairs* carry the clamp: the pins' seat-side nodes are pressed onto the socket seats
//! (normal `-e`, `e` the clamp direction: the clips pull the pins along `+e`) with an initial
//! overclosure `g0 = -F0_i / k_normal`, and a preloaded clip spring pulls the node along `e`:
//! force on the node `e (F0_i - k_clip,i e . du)`, `F0_i = preload / n_seat`, `k_clip,i =
//! k_clamp / n_seat` (the disk-spring pack acting through the outer piece's clips). At rest
//! the two balance; a lateral moment unloads the seats on one side until the pin lifts off,
//! after which only the soft clip spring resists (the first kink of Fig. 7.10).

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

use super::contact::{ContactParams, ContactSurface, NodeSurfaceContact};
use super::{non_negative, positive, Connector, ConnectorOutput, RelativeState};

/// Parameters of `law = "chuck_contact"` (besides the common connector keys `a` = the core
/// bit's `nodes` interface, `b` and `b_more` = the chuck's `nodes` interfaces, `axis` = the
/// clamp direction e).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChuckContactParams {
    /// Law tag (`"chuck_contact"`).
    #[serde(default)]
    pub law: Option<ChuckContactTag>,
    /// Normal penalty stiffness per node pair k_n \[N/m\]; in linear analyses the whole set is
    /// the `surface_tie` of the same nodes with this stiffness (closed and sticking).
    pub k_normal: f64,
    /// Stick stiffness per pair k_t \[N/m\].
    pub k_stick: f64,
    /// Friction coefficient mu \[-\].
    pub mu: f64,
    /// Normal contact damping per pair c_n \[N s/m\].
    #[serde(default)]
    pub c_normal: f64,
    /// Smooth-onset depth of the normal law \[m\] (0 = linear penalty).
    #[serde(default)]
    pub onset_depth: f64,
    /// Gap of every surface pair \[m\]; default: the gap of the geometry (node to surface).
    #[serde(default)]
    pub clearance: Option<f64>,
    /// Nodes farther than this from the chuck surface get no pair \[m\].
    pub max_distance: f64,
    /// Clamping force of the disk-spring pack on the pins \[N\] (0 = no seat pairs).
    #[serde(default)]
    pub preload: f64,
    /// Stiffness of the disk-spring pack beyond the preload \[N/m\].
    #[serde(default)]
    pub k_clamp: f64,
    /// Nodes of `a` farther than this from the axis are pin nodes \[m\]; those of them at the
    /// seat end (largest coordinate along e) get the seat pairs. Required with a preload.
    #[serde(default)]
    pub seat_radius: Option<f64>,
}

/// The tag value of the law key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChuckContactTag {
    /// `law = "chuck_contact"`.
    ChuckContact,
}

impl ChuckContactParams {
    /// Validate; errors name the connector and the field.
    pub fn validate(&self, name: &str) -> Result<(), String> {
        positive(name, "k_normal", self.k_normal)?;
        non_negative(name, "k_stick", self.k_stick)?;
        non_negative(name, "mu", self.mu)?;
        non_negative(name, "c_normal", self.c_normal)?;
        non_negative(name, "onset_depth", self.onset_depth)?;
        positive(name, "max_distance", self.max_distance)?;
        non_negative(name, "preload", self.preload)?;
        non_negative(name, "k_clamp", self.k_clamp)?;
        if let Some(c) = self.clearance {
            non_negative(name, "clearance", c)?;
        }
        if self.mu > 0.0 && self.k_stick <= 0.0 {
            return Err(super::field_err(name, "k_stick", "must be > 0 when mu > 0"));
        }
        match self.seat_radius {
            Some(r) => {
                positive(name, "seat_radius", r)?;
            }
            None if self.preload > 0.0 || self.k_clamp > 0.0 => {
                return Err(super::field_err(name, "seat_radius", "is needed with a preload (which nodes are on the pins)"));
            }
            None => {}
        }
        Ok(())
    }
}

/// Kind of a pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PairKind {
    /// Node against the chuck surface (bore, socket flanks), gap from the geometry.
    Surface,
    /// Pin node on its seat, preloaded by the clip spring.
    Seat,
}

/// The law of one node pair: contact plus, for a seat pair, the preloaded clip spring.
#[derive(Debug, Clone)]
pub struct PairLaw {
    contact: NodeSurfaceContact,
    /// Clip: (e, F0_i, k_clip,i).
    clip: Option<(Vector3<f64>, f64, f64)>,
    /// Kind.
    pub kind: PairKind,
    /// Unit normal (system axes), from the surface towards the node.
    pub normal: Vector3<f64>,
    /// Initial gap g0 \[m\] (negative: preloaded overclosure).
    pub gap0: f64,
}

impl PairLaw {
    /// A surface pair with normal `n` (unit, towards the node) and gap `g0`.
    pub fn surface(name: &str, p: &ChuckContactParams, n: Vector3<f64>, g0: f64) -> Result<Self, String> {
        Ok(PairLaw { contact: Self::contact(name, p, n, g0)?, clip: None, kind: PairKind::Surface, normal: n, gap0: g0 })
    }

    /// A seat pair: the clips pull the node along `e` with `f0` \[N\] and stiffness `kc` \[N/m\];
    /// the seat (normal -e) starts closed with the overclosure that balances `f0`.
    pub fn seat(name: &str, p: &ChuckContactParams, e: Vector3<f64>, f0: f64, kc: f64) -> Result<Self, String> {
        let n = -e;
        // Overclosure g with p(g) = f0 (linear or smooth-onset normal law).
        let (k, g0) = (p.k_normal, p.onset_depth);
        let pen = if g0 > 0.0 && f0 < 0.5 * k * g0 { (2.0 * g0 * f0 / k).sqrt() } else { f0 / k + 0.5 * g0 };
        let gap = -pen;
        Ok(PairLaw { contact: Self::contact(name, p, n, gap)?, clip: Some((e, f0, kc)), kind: PairKind::Seat, normal: n, gap0: gap })
    }

    fn contact(name: &str, p: &ChuckContactParams, n: Vector3<f64>, g0: f64) -> Result<NodeSurfaceContact, String> {
        let node = n * g0;
        NodeSurfaceContact::new(
            name,
            ContactParams {
                surface: ContactSurface::Plane { point: [0.0; 3], normal: [n.x, n.y, n.z] },
                node: [node.x, node.y, node.z],
                k_normal: p.k_normal,
                onset_depth: p.onset_depth,
                c_normal: p.c_normal,
                mu: p.mu,
                k_stick: p.k_stick,
            },
        )
    }

    /// Gap \[m\] at a relative displacement.
    pub fn gap(&self, du: &Vector3<f64>) -> f64 {
        self.gap0 + self.normal.dot(du)
    }

    /// Whether the last committed state was slipping.
    pub fn committed_slipping(&self) -> bool {
        self.contact.committed_slipping()
    }
}

impl Connector for PairLaw {
    fn name(&self) -> &str {
        self.contact.name()
    }
    /// Load on the chuck (A) and its 3x3 tangents (translations only; rotations are unused).
    fn evaluate(&self, rel: &RelativeState) -> ConnectorOutput {
        let mut out = self.contact.evaluate(rel);
        if let Some((e, f0, kc)) = self.clip {
            // Force on the node e (f0 - kc e.du); on A the negative.
            let s = e.dot(&rel.du);
            out.force += e * (kc * s - f0);
            let ke: Matrix3<f64> = e * e.transpose() * kc;
            let mut kb = out.k.fixed_view_mut::<3, 3>(0, 0);
            kb += ke;
        }
        out
    }
    fn commit(&mut self, rel: &RelativeState) {
        self.contact.commit(rel);
    }
    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}
