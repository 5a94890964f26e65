//! The six part generators, each a lattice layout plus named sets.

use super::lattice::{
    Built, Dir, Lattice, Section, breakpoints, build, count_for, subdivide, wrap_pi,
};
use super::spec::*;
use crate::mesh::{Material, Mesh};
use std::f64::consts::{PI, TAU};

const TOL: f64 = 1e-9;

fn materials(def: &PartDefinition) -> Vec<Material> {
    def.materials
        .iter()
        .map(|m| Material {
            name: m.name.clone(),
            youngs_modulus: m.youngs_modulus,
            poisson_ratio: m.poisson_ratio,
            density: m.density,
        })
        .collect()
}

fn mat(def: &PartDefinition, name: &str) -> Result<usize, String> {
    def.materials
        .iter()
        .position(|m| m.name == name)
        .ok_or_else(|| format!("material '{name}' is not defined in [[material]]"))
}

fn section(def: &PartDefinition, name: &str, material: &str) -> Result<Section, String> {
    Ok(Section { name: name.to_ascii_uppercase(), material: mat(def, material)? })
}

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    let n = n.max(1);
    (0..=n).map(|s| a + (b - a) * s as f64 / n as f64).collect()
}

fn uniform_theta(n: usize) -> Vec<f64> {
    (0..n).map(|k| TAU * k as f64 / n as f64).collect()
}

/// Angles for `count` equal features of half-angle `half` centred at 2 pi p / count:
/// `n_feat` elements across each feature, an even number (>= 2) across each gap so the
/// gap centre is a lattice column.
fn feature_theta(count: usize, half: f64, n_feat: usize, n_total: usize) -> Vec<f64> {
    let sector = TAU / count as f64;
    let gap = sector - 2.0 * half;
    let mut n_gap = ((n_total as f64 / count as f64) - n_feat as f64).round().max(2.0) as usize;
    if n_gap % 2 == 1 {
        n_gap += 1;
    }
    let mut t = Vec::new();
    for p in 0..count {
        let c = p as f64 * sector;
        for s in 0..n_feat {
            t.push(c - half + 2.0 * half * s as f64 / n_feat as f64);
        }
        for s in 0..n_gap {
            t.push(c + half + gap * s as f64 / n_gap as f64);
        }
    }
    t
}

fn revolve(r: f64, t: f64, z: f64) -> [f64; 3] {
    [r * t.cos(), r * t.sin(), z]
}

/// Axial lattice from breakpoints with a target size.
fn z_lattice(breaks: Vec<f64>, size: f64, refine: usize) -> Vec<f64> {
    subdivide(&breakpoints(breaks, TOL), |a, b| count_for(b - a, size, refine))
}

fn seat_breaks(seats: &[SeatSpec]) -> Vec<f64> {
    seats.iter().flat_map(|s| s.z).collect()
}

/// Seats as surfaces: exposed outer / inner faces whose cell centre is in the axial range.
fn add_seats(b: &mut Built, seats: &[SeatSpec]) -> Result<(), String> {
    for s in seats {
        let dir = match s.surface {
            SeatSurface::Outer => Dir::ROut,
            SeatSurface::Inner => Dir::RIn,
        };
        let lat = b.lat.clone();
        let f = b.faces(|i, k, j, d| {
            let zc = lat.center(i, k, j).2;
            d == dir && zc > s.z[0] && zc < s.z[1]
        });
        b.add_surface(&s.name, f)?;
    }
    Ok(())
}

fn add_ends_and_mantles(b: &mut Built, outer: &str, inner: Option<&str>) -> Result<(), String> {
    let nz = b.lat.nz();
    let f = b.faces(|_, _, j, d| d == Dir::ZLo && j == 0);
    b.add_surface("END_Z0", f)?;
    let f = b.faces(|_, _, j, d| d == Dir::ZHi && j + 1 == nz);
    b.add_surface("END_Z1", f)?;
    let f = b.faces(|_, _, _, d| d == Dir::ROut);
    b.add_surface(outer, f)?;
    if let Some(inner) = inner {
        let f = b.faces(|_, _, _, d| d == Dir::RIn);
        b.add_surface(inner, f)?;
    }
    Ok(())
}

/// Tube along z.
pub(crate) fn tube(def: &PartDefinition, t: &TubeSpec) -> Result<Mesh, String> {
    let f = def.refinement;
    let ro = 0.5 * t.outer_diameter;
    let ri = ro - t.wall;
    let r = linspace(ri, ro, t.n_radial * f);
    let theta = uniform_theta(t.n_circumferential * f);
    let mut zb = vec![0.0, t.length];
    zb.extend(seat_breaks(&t.seat));
    let n_ax = (t.n_axial * f) as f64;
    let z = subdivide(&breakpoints(zb, TOL), |a, b| ((n_ax * (b - a) / t.length).round() as usize).max(1));
    let mut lat = Lattice::new(r, theta, z)?;
    lat.fill((ri, ro), (0.0, t.length), None, Some(0), 0);
    let sections = [section(def, "TUBE", &t.material)?];
    let mut b = build(lat, &sections, materials(def), &revolve)?;
    add_ends_and_mantles(&mut b, "OUTER", Some("INNER"))?;
    add_seats(&mut b, &t.seat)?;
    Ok(b.mesh)
}

/// Stepped shaft; solid segments get C3D15 wedges on the axis.
pub(crate) fn stepped_shaft(def: &PartDefinition, s: &ShaftSpec) -> Result<Mesh, String> {
    let f = def.refinement;
    let mut rb = Vec::new();
    let mut zb = vec![0.0];
    let mut z0 = 0.0;
    for g in &s.segment {
        rb.push(0.5 * g.outer_diameter);
        rb.push(0.5 * g.inner_diameter);
        z0 += g.length;
        zb.push(z0);
    }
    let z_end = z0;
    zb.extend(seat_breaks(&s.seat));
    let r = subdivide(&breakpoints(rb, TOL), |a, b| count_for(b - a, s.radial_element_size, f));
    let z = z_lattice(zb, s.axial_element_size, f);
    let mut lat = Lattice::new(r, uniform_theta(s.n_circumferential * f), z)?;
    let mut sections = Vec::new();
    let mut z0 = 0.0;
    for (n, g) in s.segment.iter().enumerate() {
        let name = g.name.clone().unwrap_or_else(|| format!("SEGMENT_{}", n + 1));
        sections.push(section(def, &name, &g.material)?);
        let (ri, ro) = (0.5 * g.inner_diameter, 0.5 * g.outer_diameter);
        lat.fill((ri, ro), (z0, z0 + g.length), None, Some(n), 0);
        z0 += g.length;
    }
    let mut b = build(lat, &sections, materials(def), &revolve)?;
    let hollow = s.segment.iter().any(|g| g.inner_diameter > 0.0);
    add_ends_and_mantles(&mut b, "OUTER", hollow.then_some("INNER"))?;
    let lat = b.lat.clone();
    let steps = b.faces(|i, k, j, d| {
        let _ = (i, k);
        (d == Dir::ZLo && j > 0) || (d == Dir::ZHi && lat.z[j + 1] < z_end - TOL)
    });
    if !steps.is_empty() {
        b.add_surface("STEPS", steps)?;
    }
    add_seats(&mut b, &s.seat)?;
    Ok(b.mesh)
}

/// Sleeve with an eccentric, inclined bore. The parametric radius runs from the bore
/// (r = bore radius) to the outer surface; each z-plane section of the inclined bore
/// cylinder is an ellipse, traced exactly, and lines of constant theta on the bore are
/// generators of the bore cylinder, so all nodes lie on the true surfaces.
pub(crate) fn sleeve(def: &PartDefinition, s: &SleeveSpec) -> Result<Mesh, String> {
    let f = def.refinement;
    let ro = 0.5 * s.outer_diameter;
    let rb = 0.5 * s.bore_diameter;
    let r = linspace(rb, ro, s.n_radial * f);
    let mut zb = vec![0.0, 0.5 * s.length, s.length];
    zb.extend(seat_breaks(&s.seat));
    let z = z_lattice(zb, s.axial_element_size, f);
    let mut lat = Lattice::new(r, uniform_theta(s.n_circumferential * f), z)?;
    lat.fill((rb, ro), (0.0, s.length), None, Some(0), 0);
    let sections = [section(def, "SLEEVE", &s.material)?];
    let (e, phi, zc) = (s.eccentricity, s.inclination, 0.5 * s.length);
    let map = move |r: f64, t: f64, z: f64| {
        let w = (r - rb) / (ro - rb);
        let xc = e + (z - zc) * phi.tan();
        let inner = [xc + rb / phi.cos() * t.cos(), rb * t.sin()];
        let outer = [ro * t.cos(), ro * t.sin()];
        [inner[0] + w * (outer[0] - inner[0]), inner[1] + w * (outer[1] - inner[1]), z]
    };
    let mut b = build(lat, &sections, materials(def), &map)?;
    add_ends_and_mantles(&mut b, "OUTER", Some("BORE"))?;
    add_seats(&mut b, &s.seat)?;
    Ok(b.mesh)
}

/// Core bit: connecting end (z = 0 .. spigot length) with pins, optional end plate, tube,
/// crown at the tip (max z). Sections share nodes on a common radial lattice.
pub(crate) fn core_bit(def: &PartDefinition, c: &CoreBitSpec) -> Result<Mesh, String> {
    let f = def.refinement;
    let ce = &c.connecting_end;
    let p = &c.pins;
    let (ri_ce, ro_ce) = (0.5 * ce.inner_diameter, 0.5 * ce.outer_diameter);
    let (ri_t, ro_t) = (0.5 * c.tube.inner(), 0.5 * c.tube.outer_diameter);
    let (ri_cr, ro_cr) = (0.5 * c.crown.inner(), 0.5 * c.crown.outer_diameter);
    let r_pin = ro_ce + p.height;
    let z_ce = ce.length;
    let z_fl = z_ce + ce.flange_thickness;
    let z_te = z_fl + c.tube.length;
    let z_tip = z_te + c.crown.length;
    let (pz0, pz1) = (p.z_center - 0.5 * p.length, p.z_center + 0.5 * p.length);
    let seat = ce.seat_z.unwrap_or([0.0, z_ce]);

    let rb = breakpoints(vec![ri_ce, ro_ce, r_pin, ri_t, ro_t, ri_cr, ro_cr], TOL);
    let r = subdivide(&rb, |a, b| {
        let mid = 0.5 * (a + b);
        let mut n = count_for(b - a, c.radial_element_size, f);
        if (a - ro_ce).abs() < TOL && (b - r_pin).abs() < TOL {
            n = p.height_layers * f;
        }
        if mid > ri_t && mid < ro_t {
            n = n.max(c.tube_wall_layers * f);
        }
        n
    });
    let mut zb = vec![0.0, pz0, pz1, z_ce, z_fl, z_te, z_tip];
    zb.extend(seat);
    if let Some(sl) = &c.crown_slots {
        zb.push(z_tip - sl.depth);
    }
    let z = z_lattice(zb, c.axial_element_size, f);
    let half = (0.5 * p.width / ro_ce).asin();
    let theta = feature_theta(p.count, half, p.width_elements * f, c.n_circumferential * f);
    let mut lat = Lattice::new(r, theta, z)?;
    let sections = [
        section(def, "CONNECTING_END", &ce.material)?,
        section(def, "TUBE", &c.tube.material)?,
        section(def, "CROWN", &c.crown.material)?,
    ];
    lat.fill((ri_ce, ro_ce), (0.0, z_ce), None, Some(0), 0);
    if ce.flange_thickness > 0.0 {
        lat.fill((ri_ce.min(ri_t), ro_ce.max(ro_t)), (z_ce, z_fl), None, Some(0), 0);
    }
    lat.fill((ri_t, ro_t), (z_fl, z_te), None, Some(1), 0);
    lat.fill((ri_cr, ro_cr), (z_te, z_tip), None, Some(2), 0);
    if let Some(sl) = &c.crown_slots {
        // One lattice column per slot, nearest to (q + 1/2) * pitch.
        let nt = lat.nt();
        let centre = |k: usize| lat.center(0, k, 0).1;
        let mut cols: Vec<usize> = (0..sl.count)
            .map(|q| {
                let a = TAU * (q as f64 + 0.5) / sl.count as f64;
                (0..nt).min_by(|&x, &y| wrap_pi(centre(x) - a).abs().total_cmp(&wrap_pi(centre(y) - a).abs())).unwrap_or(0)
            })
            .collect();
        // The last slot may snap to column 0 across the seam: sort before deduplicating.
        cols.sort_unstable();
        cols.dedup();
        if cols.len() < sl.count {
            return Err(format!("crown_slots.count {} does not fit {} elements around", sl.count, nt));
        }
        let arcs: Vec<(f64, f64)> = cols.iter().map(|&k| (lat.theta_at(k), lat.theta_at(k + 1))).collect();
        lat.fill((ri_cr, ro_cr), (z_tip - sl.depth, z_tip), Some(&arcs), None, 0);
    }
    let centers: Vec<f64> = (0..p.count).map(|q| TAU * q as f64 / p.count as f64).collect();
    for (q, &tc) in centers.iter().enumerate() {
        lat.fill((ro_ce, r_pin), (pz0, pz1), Some(&[(tc - half, tc + half)]), Some(0), q as u32 + 1);
    }
    // Pins are prisms with flat, parallel flanks: above the spigot surface a point keeps its
    // lateral offset from the pin axis and moves along the pin axis.
    let cs = centers.clone();
    let map = move |r: f64, t: f64, z: f64| {
        if r > ro_ce + TOL && z > pz0 - TOL && z < pz1 + TOL {
            for &tc in &cs {
                let d = wrap_pi(t - tc);
                if d.abs() <= half + 1e-9 {
                    let lat_off = ro_ce * d.sin();
                    let along = ro_ce * d.cos() + (r - ro_ce);
                    return [
                        along * tc.cos() - lat_off * tc.sin(),
                        along * tc.sin() + lat_off * tc.cos(),
                        z,
                    ];
                }
            }
        }
        revolve(r, t, z)
    };
    let mut b = build(lat, &sections, materials(def), &map)?;
    let lat = b.lat.clone();
    let nz = lat.nz();
    let sec = |i: usize, k: usize, j: usize| lat.cell(i as isize, k as isize, j as isize);
    let tip = b.faces(|_, _, j, d| d == Dir::ZHi && j + 1 == nz);
    b.add_surface("TIP", tip)?;
    let end = b.faces(|_, _, j, d| d == Dir::ZLo && j == 0);
    b.add_surface("END_Z0", end)?;
    let bore = b.faces(|i, k, j, d| d == Dir::RIn && sec(i, k, j) == Some(0));
    b.add_surface("CONNECTING_END_BORE", bore)?;
    let seat_f = b.faces(|i, k, j, d| {
        let (rc, _, zc) = lat.center(i, k, j);
        d == Dir::ROut && rc < ro_ce && zc > seat[0] && zc < seat[1] && sec(i, k, j) == Some(0)
    });
    let mut contact = seat_f.clone();
    b.add_surface("CONNECTING_END_SEAT", seat_f)?;
    for q in 0..p.count {
        let tag = q as u32 + 1;
        let all = b.faces(|i, k, j, d| {
            lat.tag(i, k, j) == tag && matches!(d, Dir::ThLo | Dir::ThHi | Dir::ROut)
        });
        let flanks = b.faces(|i, k, j, d| lat.tag(i, k, j) == tag && matches!(d, Dir::ThLo | Dir::ThHi));
        contact.extend(flanks.iter().copied());
        b.add_surface(&format!("PIN_{tag}"), all)?;
        b.add_surface(&format!("PIN_{tag}_FLANKS"), flanks)?;
    }
    b.add_surface("CONTACT_END", contact)?;
    let to = b.faces(|i, k, j, d| d == Dir::ROut && sec(i, k, j) == Some(1));
    b.add_surface("TUBE_OUTER", to)?;
    let ti = b.faces(|i, k, j, d| d == Dir::RIn && sec(i, k, j) == Some(1));
    b.add_surface("TUBE_INNER", ti)?;
    // Sensor node: on the crown rim (outer edge of the tip face), nearest theta = 0.
    let target = [ro_cr, 0.0, z_tip];
    let tip_nodes = b.mesh.node_sets.get("TIP").cloned().unwrap_or_default();
    let best = tip_nodes
        .iter()
        .copied()
        .min_by(|&a, &bb| {
            let d = |n: usize| {
                let x = b.mesh.coords[n];
                (0..3).map(|q| (x[q] - target[q]).powi(2)).sum::<f64>()
            };
            d(a).total_cmp(&d(bb))
        })
        .ok_or("no tip nodes for SENSOR_TIP")?;
    b.mesh.node_sets.insert("SENSOR_TIP".into(), vec![best]);
    Ok(b.mesh)
}

/// Inner chuck: front ring (front face z = 0) with axial sockets, bottom plate, rear hub
/// with the threaded bore.
pub(crate) fn chuck_inner(def: &PartDefinition, s: &ChuckInnerSpec) -> Result<Mesh, String> {
    let f = def.refinement;
    let so = &s.sockets;
    let rb = 0.5 * s.connecting_end_diameter + s.clearance;
    let ro = 0.5 * s.outer_diameter;
    let rh = 0.5 * s.hub_outer_diameter;
    let rt = 0.5 * s.thread_diameter;
    let zf = s.front_length;
    let zb = zf + s.bottom_thickness;
    let ze = zb + s.hub_length;
    let r = subdivide(&breakpoints(vec![rt, rh, rb, ro], TOL), |a, b| count_for(b - a, s.radial_element_size, f));
    let mut zbr = vec![0.0, so.depth, zf, zb, ze];
    if so.chamfer > 0.0 {
        zbr.push(so.chamfer);
    }
    let z = z_lattice(zbr, s.axial_element_size, f);
    let a0 = (0.5 * so.width / rb).asin();
    let theta = feature_theta(so.count, a0, so.width_elements * f, s.n_circumferential * f);
    let mut lat = Lattice::new(r, theta, z)?;
    let sections = [section(def, "CHUCK_INNER", &s.material)?];
    lat.fill((rb, ro), (0.0, zf), None, Some(0), 0);
    let centers: Vec<f64> = (0..so.count).map(|q| TAU * q as f64 / so.count as f64).collect();
    let arcs: Vec<(f64, f64)> = centers.iter().map(|&c| (c - a0, c + a0)).collect();
    lat.fill((rb, ro), (0.0, so.depth), Some(&arcs), None, 0);
    lat.fill((rt, ro), (zf, zb), None, Some(0), 0);
    lat.fill((rt, rh), (zb, ze), None, Some(0), 0);

    // Flat, parallel socket flanks plus the mouth chamfer: the flank column is turned to the
    // angle of the flank plane at each radius; the shift fades linearly to zero at the socket
    // centre and the gap centre, so mid-side nodes stay mid-way and the morph is refinement-
    // independent.
    let g = PI / so.count as f64;
    let (w2, ch) = (0.5 * so.width, so.chamfer);
    let delta = move |r: f64, z: f64| {
        let c = if ch > 0.0 && z < ch { ch * (1.0 - z / ch) } else { 0.0 };
        ((w2 + c) / r.max(rb)).min(1.0).asin() - a0
    };
    for (rr, zz) in [(ro, zf), (rb, 0.0)] {
        if delta(rr, zz).abs() > 0.5 * a0 || a0 + delta(rr, zz) >= g * 0.9 {
            return Err(format!(
                "sockets: width {} / chamfer {} need a flank morph too large for the ring (bore radius {rb}, outer radius {ro})",
                so.width, so.chamfer
            ));
        }
    }
    let cs = centers.clone();
    let map = move |r: f64, t: f64, z: f64| {
        let mut tt = t;
        for &c in &cs {
            let d = wrap_pi(t - c);
            let e = d.abs();
            if e <= g + 1e-12 {
                let w = if e <= a0 { e / a0 } else { (g - e) / (g - a0) };
                tt = c + d.signum() * (e + delta(r, z) * w);
                break;
            }
        }
        revolve(r, tt, z)
    };
    let mut b = build(lat, &sections, materials(def), &map)?;
    let lat = b.lat.clone();
    let bore = b.faces(|i, k, j, d| d == Dir::RIn && lat.center(i, k, j).2 < zf);
    b.add_surface("BORE_CONTACT", bore)?;
    let th = b.faces(|i, k, j, d| d == Dir::RIn && lat.center(i, k, j).2 > zf);
    b.add_surface("THREAD", th)?;
    let spring = b.faces(|i, k, j, d| {
        let zc = lat.center(i, k, j).2;
        d == Dir::ZHi && zc > zf && zc < zb
    });
    b.add_surface("SPRING_SEAT", spring)?;
    let front = b.faces(|_, _, j, d| d == Dir::ZLo && j == 0);
    b.add_surface("FRONT", front)?;
    let outer = b.faces(|_, _, _, d| d == Dir::ROut);
    b.add_surface("OUTER", outer)?;
    let nearest = |t: f64| ((t / (TAU / so.count as f64)).round() as isize).rem_euclid(so.count as isize) as usize;
    for q in 0..so.count {
        let fl = b.faces(|i, k, j, d| {
            let (_, tc, zc) = lat.center(i, k, j);
            matches!(d, Dir::ThLo | Dir::ThHi) && zc < so.depth && nearest(tc) == q
        });
        b.add_surface(&format!("SOCKET_{}", q + 1), fl)?;
        let bot = b.faces(|i, k, j, d| {
            let (_, tc, zc) = lat.center(i, k, j);
            d == Dir::ZLo && j > 0 && zc < zf && nearest(tc) == q
        });
        b.add_surface(&format!("SOCKET_{}_BOTTOM", q + 1), bot)?;
    }
    Ok(b.mesh)
}

/// Outer chuck: ring (rear face z = 0 is the spring seat) with axial clips at the front.
pub(crate) fn chuck_outer(def: &PartDefinition, s: &ChuckOuterSpec) -> Result<Mesh, String> {
    let f = def.refinement;
    let (ri, ro) = (0.5 * s.inner_diameter, 0.5 * s.outer_diameter);
    let rm = 0.5 * (ri + ro);
    let half = 0.5 * s.clip_width / rm;
    let ze = s.ring_length + s.clip_length;
    let z = z_lattice(vec![0.0, s.ring_length, ze], s.axial_element_size, f);
    let theta = feature_theta(s.clip_count, half, s.clip_width_elements * f, s.n_circumferential * f);
    let mut lat = Lattice::new(linspace(ri, ro, s.n_radial * f), theta, z)?;
    lat.fill((ri, ro), (0.0, s.ring_length), None, Some(0), 0);
    for q in 0..s.clip_count {
        let c = TAU * q as f64 / s.clip_count as f64;
        lat.fill((ri, ro), (s.ring_length, ze), Some(&[(c - half, c + half)]), Some(0), q as u32 + 1);
    }
    let sections = [section(def, "CHUCK_OUTER", &s.material)?];
    let mut b = build(lat, &sections, materials(def), &revolve)?;
    let lat = b.lat.clone();
    let seat = b.faces(|_, _, j, d| d == Dir::ZLo && j == 0);
    b.add_surface("SPRING_SEAT", seat)?;
    let bore = b.faces(|_, _, _, d| d == Dir::RIn);
    b.add_surface("BORE", bore)?;
    let outer = b.faces(|_, _, _, d| d == Dir::ROut);
    b.add_surface("OUTER", outer)?;
    for q in 0..s.clip_count {
        let tag = q as u32 + 1;
        let tipf = b.faces(|i, k, j, d| lat.tag(i, k, j) == tag && d == Dir::ZHi);
        b.add_surface(&format!("CLIP_{tag}"), tipf)?;
        let fl = b.faces(|i, k, j, d| lat.tag(i, k, j) == tag && matches!(d, Dir::ThLo | Dir::ThHi));
        b.add_surface(&format!("CLIP_{tag}_FLANKS"), fl)?;
    }
    Ok(b.mesh)
}
