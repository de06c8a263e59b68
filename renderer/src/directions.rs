//! The direction conventions every stage shares (the GLSL side uses exactly these; see
//! `reference`'s module docs for the full statement): cube faces in Vulkan order and their texels,
//! equirect (u, v), and the exact solid angles of both kinds of texel.

use std::f64::consts::PI;

use glam::DVec3;

// ---------------------------------------------------------------------------------------------
// Cube maps

/// The unit direction through face coordinates (`s`, `t`) ∈ [0,1]² of cube `face` (0..5).
pub fn cube_dir(face: usize, s: f64, t: f64) -> DVec3 {
    let u = 2.0 * s - 1.0;
    let v = 2.0 * t - 1.0;
    // Vulkan spec, "Cube Map Face Selection": each face's (sc, tc, ma) solved for the direction.
    let d = match face {
        0 => DVec3::new(1.0, -v, -u),
        1 => DVec3::new(-1.0, -v, u),
        2 => DVec3::new(u, 1.0, v),
        3 => DVec3::new(u, -1.0, -v),
        4 => DVec3::new(u, -v, 1.0),
        5 => DVec3::new(-u, -v, -1.0),
        _ => panic!("cube face {face} out of range 0..6"),
    };
    d.normalize()
}

/// The unit direction through the centre of texel (column `i`, row `j`) of an `n`×`n` face.
pub fn cube_texel_dir(face: usize, n: usize, i: usize, j: usize) -> DVec3 {
    let s = (i as f64 + 0.5) / n as f64;
    let t = (j as f64 + 0.5) / n as f64;
    cube_dir(face, s, t)
}

/// The face and face coordinates (s, t) ∈ [0,1]² a (non-zero) direction hits; the inverse of
/// [`cube_dir`]. Ties between axes go to x, then y, then z.
pub fn dir_to_cube(d: DVec3) -> (usize, f64, f64) {
    let a = d.abs();
    // Vulkan spec table: (face, sc, tc, ma) by major axis and sign.
    let (face, sc, tc, ma) = if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 {
            (0, -d.z, -d.y, a.x)
        } else {
            (1, d.z, -d.y, a.x)
        }
    } else if a.y >= a.z {
        if d.y >= 0.0 {
            (2, d.x, d.z, a.y)
        } else {
            (3, d.x, -d.z, a.y)
        }
    } else if d.z >= 0.0 {
        (4, d.x, -d.y, a.z)
    } else {
        (5, -d.x, -d.y, a.z)
    };
    let s = 0.5 * (sc / ma + 1.0);
    let t = 0.5 * (tc / ma + 1.0);
    (face, s, t)
}

/// The exact solid angle of texel (`i`, `j`) of an `n`×`n` cube face (the same on every face).
///
/// On the face plane at distance 1, dω = dx·dy/(1 + x² + y²)^{3/2}, whose antiderivative is
/// A(x, y) = atan2(x·y, √(x² + y² + 1)); the texel [x0,x1]×[y0,y1] then has
/// Ω = A(x0,y0) − A(x0,y1) − A(x1,y0) + A(x1,y1).
pub fn cube_texel_solid_angle(n: usize, i: usize, j: usize) -> f64 {
    fn area(x: f64, y: f64) -> f64 {
        (x * y).atan2((x * x + y * y + 1.0).sqrt())
    }
    let step = 2.0 / n as f64;
    let x0 = i as f64 * step - 1.0;
    let x1 = (i + 1) as f64 * step - 1.0;
    let y0 = j as f64 * step - 1.0;
    let y1 = (j + 1) as f64 * step - 1.0;
    area(x0, y0) - area(x0, y1) - area(x1, y0) + area(x1, y1)
}

// ---------------------------------------------------------------------------------------------
// Equirect maps

/// Normalised equirect coordinates (u, v) ∈ [0,1]² of a (non-zero) direction:
/// u = atan2(d.x, −d.z)/(2π) + 0.5, v = acos(d.y)/π. The direction is normalised first.
pub fn equirect_uv(d: DVec3) -> (f64, f64) {
    let d = d.normalize();
    let u = d.x.atan2(-d.z) / (2.0 * PI) + 0.5;
    let v = d.y.clamp(-1.0, 1.0).acos() / PI;
    (u, v)
}

/// The unit direction at equirect coordinates (u, v): θ = π·v from +Y, φ = 2π·(u − 0.5),
/// d = (sinθ·sinφ, cosθ, −sinθ·cosφ).
pub fn equirect_dir(u: f64, v: f64) -> DVec3 {
    let theta = PI * v;
    let phi = 2.0 * PI * (u - 0.5);
    let (sin_t, cos_t) = theta.sin_cos();
    let (sin_p, cos_p) = phi.sin_cos();
    DVec3::new(sin_t * sin_p, cos_t, -sin_t * cos_p)
}

/// The exact solid angle of any texel of row `row` of a `width`×`height` equirect map:
/// ∫∫ sinθ dθ dφ over the texel = (2π/W)·(cos(iπ/H) − cos((i+1)π/H)).
pub fn equirect_texel_solid_angle(width: usize, height: usize, row: usize) -> f64 {
    let h = height as f64;
    let theta0 = row as f64 * PI / h;
    let theta1 = (row + 1) as f64 * PI / h;
    (2.0 * PI / width as f64) * (theta0.cos() - theta1.cos())
}
