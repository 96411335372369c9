//! Markley's two-vector optimal quaternion (SPEC §4.3, corrections C5, C6, C17).
//!
//! Finds `q` with `C_g^b(q) r_i ≈ b_i`, minimising Wahba's loss `Σ s_i |b_i − C r_i|²`.

use crate::math::{self, Real};
use crate::quat::{Quat, Vec3};

/// Which closed-form branch produced the quaternion (the two give the same rotation, not the
/// same sign).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Branch {
    /// The branch for `α ≥ 0`.
    AlphaNonNegative,
    /// The branch for `α < 0`.
    AlphaNegative,
}

/// A solution and how it was found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solution<R: Real = f64> {
    /// The attitude, body → nav.
    pub q: Quat<R>,
    /// Which branch produced it.
    pub branch: Branch,
    /// The C17 guard rotated the references by 180° about nav z.
    pub rotated: bool,
}

/// Markley `eps` (both precisions): cross-product norms and `gamma` below it fail (SPEC §7).
pub const MARKLEY_EPS: f64 = 1e-12;

/// Markley's solution for observations `b = [b1, b2]` of references `r = [r1, r2]`, weights
/// `s = [s1, s2]`, with the C17 guard. The guard (`T = diag(-1,-1,1)`) is valid when
/// `r3 = r1 × r2 / |r1 × r2|` is horizontal (`r3_z = 0`), as it is in every use here
/// (`r1 = e3`). Returns `None` when a cross product or `gamma` is degenerate.
pub fn markley<R: Real>(b: [&Vec3<R>; 2], r: [&Vec3<R>; 2], s: [R; 2]) -> Option<Solution<R>> {
    solve(b, r, s, true)
}

/// The formula without the guard (test vectors only; singular at `b3 = -r3`).
pub fn markley_unguarded<R: Real>(
    b: [&Vec3<R>; 2],
    r: [&Vec3<R>; 2],
    s: [R; 2],
) -> Option<Solution<R>> {
    solve(b, r, s, false)
}

fn solve<R: Real>(
    [b1, b2]: [&Vec3<R>; 2],
    [r1, r2]: [&Vec3<R>; 2],
    [s1, s2]: [R; 2],
    guard: bool,
) -> Option<Solution<R>> {
    let bx = b1.cross(b2);
    let rx = r1.cross(r2);
    let (nb, nr) = (bx.norm(), rx.norm());
    if !(nb >= R::c(MARKLEY_EPS) && nr >= R::c(MARKLEY_EPS)) {
        return None;
    }
    let b3 = bx / nb;
    let (mut r1, mut r2, mut r3) = (*r1, *r2, rx / nr);
    let rotated = guard && b3.dot(&r3) < R::ZERO;
    if rotated {
        let t = |v: &Vec3<R>| Vec3::new(-v.x, -v.y, v.z);
        r1 = t(&r1);
        r2 = t(&r2);
        r3 = t(&r3);
    }
    let c = b3.dot(&r3);
    let s = b1.cross(&r1) * s1 + b2.cross(&r2) * s2;
    let b3xr3 = b3.cross(&r3);
    let alpha = (R::ONE + c) * (s1 * b1.dot(&r1) + s2 * b2.dot(&r2)) + b3xr3.dot(&s);
    let b3pr3 = b3 + r3;
    let beta = b3pr3.dot(&s);
    finish(alpha, beta, c, &b3xr3, &b3pr3, rotated)
}

/// The closed form from `alpha`, `beta`, `c = b3·r3`, `b3 × r3` and `b3 + r3`.
#[inline(always)]
fn finish<R: Real>(
    alpha: R,
    beta: R,
    c: R,
    b3xr3: &Vec3<R>,
    b3pr3: &Vec3<R>,
    rotated: bool,
) -> Option<Solution<R>> {
    let gamma = math::sqrt(alpha * alpha + beta * beta);
    if !(gamma >= R::c(MARKLEY_EPS)) {
        return None;
    }
    let opc = R::ONE + c;
    let (q, branch) = if alpha >= R::ZERO {
        let ga = gamma + alpha;
        let k = R::ONE / (R::c(2.0) * math::sqrt(gamma * ga * opc));
        let v = (b3xr3 * ga + b3pr3 * beta) * k;
        (
            Quat::new(ga * opc * k, v.x, v.y, v.z),
            Branch::AlphaNonNegative,
        )
    } else {
        let gma = gamma - alpha;
        let k = R::ONE / (R::c(2.0) * math::sqrt(gamma * gma * opc));
        let v = (b3xr3 * beta + b3pr3 * gma) * k;
        (
            Quat::new(beta * opc * k, v.x, v.y, v.z),
            Branch::AlphaNegative,
        )
    };
    if !q.is_finite() {
        return None;
    }
    let q = if rotated {
        Quat::new(-q.z, -q.y, q.x, q.w)
    } else {
        q
    };
    Some(Solution { q, branch, rotated })
}

/// [`markley`] specialised to the FCF geometry of SPEC §4.4: `b1 = a_hat`, `b2 = m`,
/// `r1 = e3`, `r2 = (m_n, 0, m_d)`, where `m_n = sqrt(1 − m_d²) = |a_hat × m|` (both unit).
/// Then `r3 = e2`, so every product with a reference vector is a component pick. Same result
/// as the general form to rounding (tested); about half the arithmetic.
#[inline(always)]
pub fn markley_dynamic_ref<R: Real>(
    a_hat: &Vec3<R>,
    m: &Vec3<R>,
    m_n: R,
    m_d: R,
    s1: R,
    s2: R,
) -> Option<Solution<R>> {
    if !(m_n >= R::c(MARKLEY_EPS)) {
        return None;
    }
    let b3 = a_hat.cross(m) * (R::ONE / m_n);
    // Guard: b3·r3 = b3_y < 0 → use T r2 = (−m_n, 0, m_d), T r3 = −e2.
    let rotated = b3.y < R::ZERO;
    let sg = if rotated { -R::ONE } else { R::ONE };
    let r2x = sg * m_n;
    let c = sg * b3.y;
    // s = s1 (b1 × e3) + s2 (b2 × r2)
    let s = Vec3::new(
        s1 * a_hat.y + s2 * (m.y * m_d),
        -s1 * a_hat.x + s2 * (m.z * r2x - m.x * m_d),
        -s2 * (m.y * r2x),
    );
    // b3 × r3 with r3 = (0, sg, 0), and b3 + r3.
    let b3xr3 = Vec3::new(-sg * b3.z, R::ZERO, sg * b3.x);
    let b3pr3 = Vec3::new(b3.x, b3.y + sg, b3.z);
    let alpha = opc_dot(c, s1 * a_hat.z + s2 * (m.x * r2x + m.z * m_d)) + b3xr3.dot(&s);
    let beta = b3pr3.dot(&s);
    finish(alpha, beta, c, &b3xr3, &b3pr3, rotated)
}

#[inline(always)]
fn opc_dot<R: Real>(c: R, d: R) -> R {
    (R::ONE + c) * d
}
