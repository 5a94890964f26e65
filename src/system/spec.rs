//! The system model file (TOML, SI units): what the machine is made of and how it moves.
//!
//! ```toml
//! units = "SI"
//! name = "core drill"
//! [operating]
//! speed_range_rpm = [500.0, 3000.0]   # of the reference rotor
//! reference = "shaft"                 # a spinning frame
//! variant = "hand"                    # connectors tagged with other variants are left out
//! [[frame]]                           # kinematic tree; the root is "ground"
//! name = "sleeve"; parent = "housing"; origin = [0, 0, 0.1]; rotation = [0, 0, 0]
//! spin_axis = [0, 0, 1]; speed_ratio = 0.25   # spins about its own z at 0.25 x reference
//! [[part]]      name = "shaft"; frame = "shaft"; recipe = "../reductions/drive_shaft.toml"
//! [[rigid_body]] name = "housing"; frame = "housing"; mass = 3.0; centre = [..]; inertia = [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]
//! [[connector]] name = "b1"; a = "sleeve.bearing_front"; b = "shaft.bearing_front"; law = "linear"; stiffness = [..6]
//! [[sensor]]    name = "tip_y"; point = "core_bit.tip"; direction = [0, 1, 0]; relative_to = "housing"
//! [[imbalance]] name = "crown"; body = "core_bit"; at = [..]; mass = 0.001
//! [[order]]     name = "2x shaft"; rotor = "shaft"; multiple = 2.0
//! [nonlinear]   drag = [b, c]; f_cut_hz = 1000.0   # runup --nonlinear; connectors opt in
//!                                                  # with `nonlinear = true`
//! ```
//! Positions are metres, rotations are rotation vectors in radians, masses kg, inertias kg m^2.

use serde::Deserialize;
use std::path::PathBuf;

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemFile {
    /// Must be "SI".
    pub units: String,
    /// Model name.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Operating range and reference rotor.
    pub operating: OperatingSpec,
    /// Linear-analysis settings.
    #[serde(default)]
    pub analysis: AnalysisSpec,
    /// Kinematic tree.
    #[serde(default, rename = "frame")]
    pub frames: Vec<FrameSpec>,
    /// Flexible parts (Craig-Bampton superelements).
    #[serde(default, rename = "part")]
    pub parts: Vec<PartSpec>,
    /// Rigid bodies.
    #[serde(default, rename = "rigid_body")]
    pub rigid_bodies: Vec<RigidBodySpec>,
    /// Connectors (raw tables; the law is parsed per connector so errors can name it).
    #[serde(default, rename = "connector")]
    pub connectors: Vec<toml::Table>,
    /// Sensors.
    #[serde(default, rename = "sensor")]
    pub sensors: Vec<SensorSpec>,
    /// Imbalance masses.
    #[serde(default, rename = "imbalance")]
    pub imbalances: Vec<ImbalanceSpec>,
    /// Extra excitation orders.
    #[serde(default, rename = "order")]
    pub orders: Vec<OrderSpec>,
    /// Settings of the nonlinear time integration (`runup --nonlinear`).
    #[serde(default)]
    pub nonlinear: NonlinearSpec,
}

/// Settings of the nonlinear run-up ([`crate::system::nonlinear`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NonlinearSpec {
    /// Drag torque on the reference rotor, T = b Omega + c tanh(Omega / omega_reg):
    /// [b (N m s/rad), c (N m)] (dissertation eqs. 5.6-5.8, fitted from a run-down).
    #[serde(default)]
    pub drag: [f64; 2],
    /// Regularization speed of the Coulomb part of the drag (rad/s).
    #[serde(default = "one")]
    pub drag_omega_reg: f64,
    /// Modes at rest kept in the reduced basis: those up to this frequency (Hz); default
    /// 2.5 x `analysis.f_max_hz`.
    #[serde(default)]
    pub f_cut_hz: Option<f64>,
    /// Generalized-alpha rho_inf of a nonlinear run (run-up, hammer) that evaluates a contact
    /// set (`chuck_contact`); default 0. The contact's penalty directions on the basis
    /// (100 kHz - 1 MHz) are quasi-static at the run-up's step and must not ring: with
    /// rho_inf = 0.9 their spurious oscillation enters every step's predictor and Newton
    /// searches the contact states far from the solution.
    #[serde(default)]
    pub contact_rho_inf: f64,
}

impl Default for NonlinearSpec {
    fn default() -> Self {
        NonlinearSpec { drag: [0.0, 0.0], drag_omega_reg: 1.0, f_cut_hz: None, contact_rho_inf: 0.0 }
    }
}

/// Operating range.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingSpec {
    /// Speed range of the reference rotor (rpm).
    pub speed_range_rpm: [f64; 2],
    /// The reference rotor (a spinning frame).
    pub reference: String,
    /// Active variant ("" = only untagged connectors).
    #[serde(default)]
    pub variant: String,
}

/// Settings of the linear analyses.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalysisSpec {
    /// System modes kept for Campbell diagrams and FRFs of large systems.
    #[serde(default = "default_modes")]
    pub modes: usize,
    /// Systems with at most this many DOFs are solved in full (no modal projection).
    #[serde(default = "default_full_limit")]
    pub full_limit: usize,
    /// Highest frequency of interest (Hz) for plots and FRFs.
    #[serde(default = "default_fmax")]
    pub f_max_hz: f64,
    /// Include centrifugal stress stiffening (with its convective counterpart) for parts
    /// that have it.
    #[serde(default)]
    pub stress_stiffening: bool,
    /// Whirl is measured at this point ("part.interface" or rigid body); default: all
    /// spinning reference nodes.
    #[serde(default)]
    pub whirl_reference: Option<String>,
}

fn default_modes() -> usize {
    40
}
fn default_full_limit() -> usize {
    600
}
fn default_fmax() -> f64 {
    1000.0
}

impl Default for AnalysisSpec {
    fn default() -> Self {
        AnalysisSpec {
            modes: default_modes(),
            full_limit: default_full_limit(),
            f_max_hz: default_fmax(),
            stress_stiffening: false,
            whirl_reference: None,
        }
    }
}

/// A frame of the kinematic tree, fixed in its parent at the reference configuration and
/// optionally spinning about one of its own axes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameSpec {
    /// Name.
    pub name: String,
    /// Parent frame ("ground" for the root).
    #[serde(default = "ground")]
    pub parent: String,
    /// Origin in the parent frame (m).
    #[serde(default)]
    pub origin: [f64; 3],
    /// Orientation: rotation vector relative to the parent (rad): offsets and tilt angles.
    #[serde(default)]
    pub rotation: [f64; 3],
    /// Spin axis in this frame's axes; the frame spins about it relative to its parent.
    #[serde(default)]
    pub spin_axis: Option<[f64; 3]>,
    /// Spin speed relative to the parent, as a multiple of the reference rotor's speed
    /// (set by belts and gears). Ignored without `spin_axis`.
    #[serde(default = "one")]
    pub speed_ratio: f64,
}

fn ground() -> String {
    "ground".into()
}
fn one() -> f64 {
    1.0
}

/// A flexible part.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// Name.
    pub name: String,
    /// Frame the part is fixed to.
    #[serde(default = "ground")]
    pub frame: String,
    /// Reduction recipe (or a mesh or part TOML with interfaces), relative to the system file.
    pub recipe: PathBuf,
    /// Origin of the part coordinates in the frame (m).
    #[serde(default)]
    pub origin: [f64; 3],
    /// Rotation vector of the part coordinates in the frame (rad).
    #[serde(default)]
    pub rotation: [f64; 3],
    /// Rayleigh damping (alpha [1/s], beta [s]).
    #[serde(default)]
    pub rayleigh: Option<[f64; 2]>,
    /// Modal damping ratio of the retained fixed-interface modes.
    #[serde(default)]
    pub modal_damping: Option<f64>,
}

/// A rigid body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidBodySpec {
    /// Name.
    pub name: String,
    /// Frame the body is fixed to.
    #[serde(default = "ground")]
    pub frame: String,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the frame (m).
    #[serde(default)]
    pub centre: [f64; 3],
    /// Inertia about the centre in frame axes: [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] (kg m^2).
    pub inertia: [f64; 6],
}

/// A sensor: displacement of a point along a direction, absolute or relative to a body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// Name.
    pub name: String,
    /// "part.interface" or a rigid body.
    pub point: String,
    /// Position (system coordinates, m); default: the interface's reference point or the
    /// body's centre.
    #[serde(default)]
    pub at: Option<[f64; 3]>,
    /// Measuring direction (system coordinates).
    pub direction: [f64; 3],
    /// Measure relative to this body (same point); default absolute.
    #[serde(default)]
    pub relative_to: Option<String>,
}

/// An imbalance (or any added point) mass.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImbalanceSpec {
    /// Name.
    pub name: String,
    /// "part.interface" or a rigid body carrying the mass.
    pub body: String,
    /// Position (system coordinates, m).
    pub at: [f64; 3],
    /// Mass (kg).
    pub mass: f64,
}

/// An extra excitation order.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrderSpec {
    /// Label, e.g. "2x shaft".
    pub name: String,
    /// Rotor (spinning frame) whose speed the order multiplies.
    pub rotor: String,
    /// Multiple of that rotor's speed.
    pub multiple: f64,
}

/// Common keys of a connector table; the rest is the law.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConnectorCommon {
    /// Name.
    pub name: String,
    /// First body: "ground", a rigid body, or "part.interface".
    pub a: String,
    /// Second body.
    pub b: String,
    /// Location (system coordinates, m); default: the point of `b` (or of `a` if `b` is ground).
    #[serde(default)]
    pub at: Option<[f64; 3]>,
    /// Connector z axis (system coordinates); default: the spin axis of b's frame, else z.
    #[serde(default)]
    pub axis: Option<[f64; 3]>,
    /// Connector x axis hint (system coordinates), for anisotropic laws.
    #[serde(default)]
    pub x_axis: Option<[f64; 3]>,
    /// Present only in these variants (empty: always).
    #[serde(default)]
    pub variants: Vec<String>,
    /// Linearization: "tangent" (default) or "secant".
    #[serde(default)]
    pub linearize: Option<String>,
    /// Secant amplitude (m, rad).
    #[serde(default)]
    pub amplitude: Option<f64>,
    /// Working point: relative translation (m) of b against a, connector frame.
    #[serde(default)]
    pub working_du: Option<[f64; 3]>,
    /// Working point: relative rotation (rad).
    #[serde(default)]
    pub working_dtheta: Option<[f64; 3]>,
    /// Static load on a (N, connector frame): the working point (tangent at a static
    /// preload) is found from it.
    #[serde(default)]
    pub static_load: Option<[f64; 3]>,
    /// For `surface_tie`: further node interfaces of b's part joined with `b`.
    #[serde(default)]
    pub b_more: Vec<String>,
    /// Evaluate the law nonlinearly (on its attachment kinematics, with its tangent) in
    /// `runup --nonlinear`; linear analyses always use the linearization.
    #[serde(default)]
    pub nonlinear: bool,
}

/// Laws defined at system level (linear ones); the nonlinear laws come from
/// [`crate::connectors::ConnectorSpec`].
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum SystemLaw {
    /// Linear spring-damper, diagonal in the connector frame.
    Linear {
        /// x, y, z (N/m), rx, ry, rz (N m/rad).
        stiffness: [f64; 6],
        /// Damping, same order (N s/m, N m s/rad).
        #[serde(default)]
        damping: [f64; 6],
    },
    /// Rigid tie (penalty), e.g. a thread linearized as tied.
    Tie {
        /// Penalty stiffness (N/m).
        #[serde(default = "tie_k")]
        stiffness: f64,
        /// Rotational penalty stiffness (N m/rad), default the same number as `stiffness`.
        #[serde(default)]
        rotational_stiffness: Option<f64>,
    },
    /// Node-by-node tie of a `nodes` interface to the nearest nodes of other interfaces
    /// (contact linearized as closed and sticking).
    SurfaceTie {
        /// Normal/tangential stiffness per node pair (N/m).
        stiffness: f64,
        /// Pairs farther apart are left open (m).
        max_distance: f64,
    },
}

fn tie_k() -> f64 {
    1e10
}
