//! The small nonsymmetric eigenproblems of the realization's sweep over orders, solved
//! for what the sweep needs: every eigenvalue, and the eigenvectors of only the few
//! eigenvalues the stabilization check asks about.
//!
//! A state matrix `A` is reduced once to upper Hessenberg form `H = QᵀAQ` by Householder
//! reflections; its eigenvalues are those of `H` by the Francis double-shift QR
//! iteration without accumulating a Schur form or its vectors (a plain-`f64` port of
//! faer 0.24's `lahqr`, itself LAPACK's `dlahqr`, with `want_t = false`: about a third
//! of the work of a full eigendecomposition on these sizes); an eigenvector is then one
//! `O(n²)` Hessenberg solve of `(H − λI) x = b` (inverse iteration), on demand.

use faer::c64;

/// A square matrix in Hessenberg form with the reflections that made it, row-major.
pub(crate) struct Hessenberg {
    n: usize,
    /// `H`, row-major (`h[i * n + j]`), zero below the first subdiagonal.
    h: Vec<f64>,
    /// The reflection of each column `k`: `I − t v vᵀ` on rows `k+1..n`, `v` with a
    /// leading 1 (not stored) and the tail here.
    reflectors: Vec<(f64, Vec<f64>)>,
}

/// Householder reflection of `(head, tail)` (faer's `make_householder_in_place`): the
/// tail becomes the essential part of `v` (leading 1 implied), `head` becomes `β`, and
/// the factor `t` of `I − t v vᵀ` is returned (0 when the tail is already zero).
fn householder(head: &mut f64, tail: &mut [f64]) -> f64 {
    // Unscaled sums of squares (not `hypot`, a tenth of the QR iteration's time): the
    // entries are those of a state matrix from orthonormal columns, far from overflow.
    let tail_squares = tail.iter().map(|x| x * x).sum::<f64>();
    let tail_norm = tail_squares.sqrt();
    let mut head_norm = head.abs();
    if head_norm < f64::MIN_POSITIVE {
        *head = 0.0;
        head_norm = 0.0;
    }
    if tail_norm < f64::MIN_POSITIVE {
        return 0.0;
    }
    let norm = (head_norm * head_norm + tail_squares).sqrt();
    let signed_norm = if head_norm != 0.0 {
        (*head / head_norm) * norm
    } else {
        norm
    };
    let inverse = 1.0 / (*head + signed_norm);
    tail.iter_mut().for_each(|x| *x *= inverse);
    *head = -signed_norm;
    let tau = 0.5 * (1.0 + (tail_norm * inverse.abs()).powi(2));
    1.0 / tau
}

impl Hessenberg {
    /// The Hessenberg form of the `n × n` matrix `a`, given by `a(i, j)`.
    pub fn of(n: usize, a: impl Fn(usize, usize) -> f64) -> Hessenberg {
        let mut h: Vec<f64> = (0..n * n).map(|k| a(k / n, k % n)).collect();
        let mut reflectors = Vec::with_capacity(n.saturating_sub(2));
        let mut w = vec![0.0; n];
        for k in 0..n.saturating_sub(2) {
            let mut head = h[(k + 1) * n + k];
            let mut tail: Vec<f64> = (k + 2..n).map(|i| h[i * n + k]).collect();
            let t = householder(&mut head, &mut tail);
            h[(k + 1) * n + k] = head;
            (k + 2..n).for_each(|i| h[i * n + k] = 0.0);
            if t != 0.0 {
                let mut v = vec![0.0; n];
                v[k + 1] = 1.0;
                v[k + 2..].copy_from_slice(&tail);
                // From the left on rows k+1..n (columns k+1..n; column k is done).
                w[k + 1..].fill(0.0);
                for i in k + 1..n {
                    let row = &h[i * n + k + 1..(i + 1) * n];
                    w[k + 1..]
                        .iter_mut()
                        .zip(row)
                        .for_each(|(w, h)| *w += v[i] * h);
                }
                for i in k + 1..n {
                    let f = t * v[i];
                    let row = &mut h[i * n + k + 1..(i + 1) * n];
                    row.iter_mut()
                        .zip(&w[k + 1..])
                        .for_each(|(h, w)| *h -= f * w);
                }
                // From the right on columns k+1..n, every row.
                for row in h.chunks_exact_mut(n) {
                    let row = &mut row[k + 1..];
                    let f = t * row.iter().zip(&v[k + 1..]).map(|(h, v)| h * v).sum::<f64>();
                    row.iter_mut()
                        .zip(&v[k + 1..])
                        .for_each(|(h, v)| *h -= f * v);
                }
            }
            reflectors.push((t, tail));
        }
        Hessenberg { n, h, reflectors }
    }

    /// `Qᵀ x` (`A = Q H Qᵀ`): a vector in the Hessenberg coordinates.
    pub fn to_hessenberg(&self, x: &mut [f64]) {
        for (k, (t, tail)) in self.reflectors.iter().enumerate() {
            let s = x[k + 1]
                + tail
                    .iter()
                    .zip(&x[k + 2..])
                    .map(|(v, x)| v * x)
                    .sum::<f64>();
            let f = t * s;
            x[k + 1] -= f;
            x[k + 2..]
                .iter_mut()
                .zip(tail)
                .for_each(|(x, v)| *x -= f * v);
        }
    }

    /// Every eigenvalue, in the order of the quasi-triangular form's diagonal; `None`
    /// when the iteration does not converge.
    pub fn eigenvalues(&self) -> Option<Vec<c64>> {
        let mut h = self.h.clone();
        eigenvalues_in_place(&mut h, self.n)
    }

    /// The right and left eigenvectors of the eigenvalue `lambda`, in the Hessenberg
    /// coordinates, up to scale: one step of inverse iteration each from a vector of
    /// ones, through one factorization of `H − λI` (Gaussian elimination with
    /// adjacent-row pivoting, `O(n²)` on a Hessenberg matrix; a zero pivot replaced by
    /// `ε‖H‖`), which solves `(H − λI) x = b` and its transpose alike.
    pub fn eigenvectors(&self, lambda: c64) -> (Vec<c64>, Vec<c64>) {
        let factors = ShiftedFactors::new(self, lambda);
        (factors.solve(), factors.solve_transpose())
    }
}

/// `E S (H − λI) = U` for an upper Hessenberg `H`: `U` upper triangular, row-major, and
/// `E S` the eliminations, step `k` a swap of rows `k` and `k+1` (when `swapped[k]`)
/// followed by row `k+1` less `multipliers[k]` times row `k`.
struct ShiftedFactors {
    n: usize,
    u: Vec<c64>,
    multipliers: Vec<c64>,
    swapped: Vec<bool>,
}

impl ShiftedFactors {
    fn new(hessenberg: &Hessenberg, lambda: c64) -> ShiftedFactors {
        let n = hessenberg.n;
        let h = &hessenberg.h;
        let scale = h.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let tiny = c64::new(f64::EPSILON * scale.max(f64::MIN_POSITIVE), 0.0);
        let mut u: Vec<c64> = h.iter().map(|&v| c64::new(v, 0.0)).collect();
        (0..n).for_each(|i| u[i * n + i] -= lambda);
        let mut multipliers = Vec::with_capacity(n);
        let mut swapped = Vec::with_capacity(n);
        for k in 0..n.saturating_sub(1) {
            let (top, rest) = u[k * n..].split_at_mut(n);
            let next = &mut rest[..n];
            let swap = next[k].norm() > top[k].norm();
            if swap {
                top[k..].swap_with_slice(&mut next[k..]);
            }
            if top[k] == c64::new(0.0, 0.0) {
                top[k] = tiny;
            }
            let l = next[k] / top[k];
            for (below, above) in next[k..].iter_mut().zip(&top[k..]) {
                *below -= l * above;
            }
            multipliers.push(l);
            swapped.push(swap);
        }
        if n > 0 && u[n * n - 1] == c64::new(0.0, 0.0) {
            u[n * n - 1] = tiny;
        }
        ShiftedFactors {
            n,
            u,
            multipliers,
            swapped,
        }
    }

    /// `x` of `(H − λI) x = 1`.
    fn solve(&self) -> Vec<c64> {
        let n = self.n;
        let mut b = vec![c64::new(1.0, 0.0); n];
        for (k, (&l, &swap)) in self.multipliers.iter().zip(&self.swapped).enumerate() {
            if swap {
                b.swap(k, k + 1);
            }
            let above = b[k];
            b[k + 1] -= l * above;
        }
        for i in (0..n).rev() {
            let row = &self.u[i * n..(i + 1) * n];
            let s: c64 = row[i + 1..]
                .iter()
                .zip(&b[i + 1..])
                .map(|(u, x)| u * x)
                .sum();
            b[i] = (b[i] - s) / row[i];
        }
        b
    }

    /// `y` of `(H − λI)ᵀ y = 1`: `Uᵀ z = 1`, then `y = (E S)ᵀ z`.
    fn solve_transpose(&self) -> Vec<c64> {
        let n = self.n;
        let mut z = vec![c64::new(1.0, 0.0); n];
        for i in 0..n {
            z[i] /= self.u[i * n + i];
            let zi = z[i];
            let row = &self.u[i * n..(i + 1) * n];
            for (zj, u) in z[i + 1..].iter_mut().zip(&row[i + 1..]) {
                *zj -= u * zi;
            }
        }
        for k in (0..n.saturating_sub(1)).rev() {
            let below = z[k + 1];
            z[k] -= self.multipliers[k] * below;
            if self.swapped[k] {
                z.swap(k, k + 1);
            }
        }
        z
    }
}

/// The eigenvalues of the 2 × 2 `[[a00, a01], [a10, a11]]` (faer's `lahqr_eig22`), the
/// shifts of a double-shift step.
fn eig22(a00: f64, a01: f64, a10: f64, a11: f64) -> (c64, c64) {
    let s = a00.abs() + a01.abs() + a10.abs() + a11.abs();
    if s == 0.0 {
        return (c64::new(0.0, 0.0), c64::new(0.0, 0.0));
    }
    let (a00, a01, a10, a11) = (a00 / s, a01 / s, a10 / s, a11 / s);
    let tr = (a00 + a11) * 0.5;
    let det = (a00 - tr).powi(2) + a01 * a10;
    if det >= 0.0 {
        let rtdisc = det.sqrt();
        (
            c64::new(s * (tr + rtdisc), 0.0),
            c64::new(s * (tr - rtdisc), 0.0),
        )
    } else {
        let rtdisc = (-det).sqrt();
        (c64::new(s * tr, s * rtdisc), c64::new(s * tr, -s * rtdisc))
    }
}

/// The eigenvalues of a deflated 2 × 2 block from its standardized Schur form (faer's
/// `lahqr_schur22`, LAPACK's `dlanv2`, the rotation itself not kept).
fn schur22(mut a: f64, mut b: f64, mut c: f64, mut d: f64) -> (c64, c64) {
    let eps = f64::EPSILON;
    let safmn2 = (f64::MIN_POSITIVE / eps).sqrt();
    let safmx2 = 1.0 / safmn2;
    let opposite = |b: f64, c: f64| (b > 0.0) != (c > 0.0);
    if c == 0.0 {
    } else if b == 0.0 {
        std::mem::swap(&mut a, &mut d);
        b = -c;
        c = 0.0;
    } else if a == d && opposite(b, c) {
    } else {
        let mut temp = a - d;
        let mut p = temp * 0.5;
        let bcmax = b.abs().max(c.abs());
        let bcmin = if opposite(b, c) {
            -b.abs().min(c.abs())
        } else {
            b.abs().min(c.abs())
        };
        let scale = p.abs().max(bcmax);
        let z = (p / scale) * p + (bcmax / scale) * bcmin;
        if z >= 4.0 * eps {
            let root = scale.sqrt() * z.sqrt();
            let z = p + if p < 0.0 { -root } else { root };
            a = d + z;
            d -= (bcmax / z) * bcmin;
            b -= c;
            c = 0.0;
        } else {
            let mut sigma = b + c;
            for _ in 0..20 {
                let scale = temp.abs().max(sigma.abs());
                if scale >= safmx2 {
                    sigma *= safmn2;
                    temp *= safmn2;
                } else if scale <= safmn2 {
                    sigma *= safmx2;
                    temp *= safmx2;
                } else {
                    break;
                }
            }
            p = temp * 0.5;
            let tau = sigma.hypot(temp);
            let cs = ((1.0 + sigma.abs() / tau) * 0.5).sqrt();
            let sign = if sigma < 0.0 { 1.0 } else { -1.0 };
            let sn = sign * p / (tau * cs);
            let (aa, bb) = (a * cs + b * sn, -a * sn + b * cs);
            let (cc, dd) = (c * cs + d * sn, -c * sn + d * cs);
            b = bb * cs + dd * sn;
            c = -aa * sn + cc * cs;
            let mean = (aa * cs + cc * sn + (-bb * sn + dd * cs)) * 0.5;
            a = mean;
            d = mean;
            if c != 0.0 && b != 0.0 && !opposite(b, c) {
                let root = b.abs().sqrt() * c.abs().sqrt();
                let p = if c > 0.0 { root } else { -root };
                a = mean + p;
                d = mean - p;
                b -= c;
                c = 0.0;
            }
        }
    }
    if c != 0.0 {
        let im = b.abs().sqrt() * c.abs().sqrt();
        (c64::new(a, im), c64::new(d, -im))
    } else {
        (c64::new(a, 0.0), c64::new(d, 0.0))
    }
}

/// The first column of `(H − s₁)(H − s₂)` for the leading `nr × nr` (2 or 3) block of
/// `h` at `(i, i)`, scaled (faer's `lahqr_shiftcolumn`).
fn shift_column(h: &[f64], n: usize, i: usize, nr: usize, s1: c64, s2: c64) -> [f64; 3] {
    let at = |r: usize, c: usize| h[(i + r) * n + i + c];
    if nr == 2 {
        let s = (at(0, 0) - s2.re).abs() + s2.im.abs() + at(1, 0).abs();
        if s == 0.0 {
            return [0.0; 3];
        }
        let h10s = at(1, 0) / s;
        [
            h10s * at(0, 1) + (at(0, 0) - s1.re) * ((at(0, 0) - s2.re) / s) - s1.im * (s2.im / s),
            h10s * (at(0, 0) + at(1, 1) - s1.re - s2.re),
            0.0,
        ]
    } else {
        let s = (at(0, 0) - s2.re).abs() + s2.im.abs() + at(1, 0).abs() + at(2, 0).abs();
        if s == 0.0 {
            return [0.0; 3];
        }
        let (h10s, h20s) = (at(1, 0) / s, at(2, 0) / s);
        [
            (at(0, 0) - s1.re) * ((at(0, 0) - s2.re) / s) - s1.im * (s2.im / s)
                + at(0, 1) * h10s
                + at(0, 2) * h20s,
            h10s * (at(0, 0) + at(1, 1) - s1.re - s2.re) + at(1, 2) * h20s,
            h20s * (at(0, 0) + at(2, 2) - s1.re - s2.re) + at(2, 1) * h10s,
        ]
    }
}

/// The eigenvalues of the upper Hessenberg `h` (`n × n`, row-major, overwritten) by
/// the double-shift QR iteration on the active block only (faer's `lahqr` with
/// `want_t = false`, `ilo = 0`, `ihi = n`); `None` when it does not converge.
fn eigenvalues_in_place(h: &mut [f64], n: usize) -> Option<Vec<c64>> {
    let eps = f64::EPSILON;
    let small = f64::MIN_POSITIVE / eps;
    let at = |i: usize, j: usize| i * n + j;
    let mut w = vec![c64::new(0.0, 0.0); n];
    let itmax = 30 * n.max(10);
    let (mut k_defl, mut istart, mut istop) = (0usize, 0usize, n);
    for iteration in 0..=itmax {
        if iteration == itmax {
            return None;
        }
        if istart + 1 >= istop {
            if istart + 1 == istop {
                w[istart] = c64::new(h[at(istart, istart)], 0.0);
            }
            break;
        }
        istart = deflation_point(h, n, istart, istop, eps, small);
        if istart + 1 == istop {
            k_defl = 0;
            w[istart] = c64::new(h[at(istart, istart)], 0.0);
            (istop, istart) = (istart, 0);
            continue;
        }
        if istart + 2 == istop {
            let (s1, s2) = schur22(
                h[at(istart, istart)],
                h[at(istart, istart + 1)],
                h[at(istart + 1, istart)],
                h[at(istart + 1, istart + 1)],
            );
            (w[istart], w[istart + 1]) = (s1, s2);
            k_defl = 0;
            (istop, istart) = (istart, 0);
            continue;
        }
        k_defl += 1;
        let (s1, s2) = shifts(h, n, istop, k_defl);
        let first = bulge_start(h, n, istart, istop, s1, s2, eps);
        chase(h, n, istart, istop, first, s1, s2);
    }
    Some(w)
}

/// Where the active block `istart..istop` splits: the last negligible subdiagonal
/// entry (set to zero), by the conservative criterion of Ahues and Tisseur.
fn deflation_point(
    h: &mut [f64],
    n: usize,
    istart: usize,
    istop: usize,
    eps: f64,
    small: f64,
) -> usize {
    let at = |i: usize, j: usize| i * n + j;
    for i in (istart + 1..istop).rev() {
        let sub = h[at(i, i - 1)].abs();
        if sub < small {
            h[at(i, i - 1)] = 0.0;
            return i;
        }
        let mut tst = h[at(i - 1, i - 1)].abs() + h[at(i, i)].abs();
        if tst == 0.0 {
            if i >= 2 {
                tst += h[at(i - 1, i - 2)].abs();
            }
            if i + 1 < n {
                tst += h[at(i + 1, i)].abs();
            }
        }
        if sub <= eps * tst {
            let above = h[at(i - 1, i)].abs();
            let (ab, ba) = (sub.max(above), sub.min(above));
            let gap = (h[at(i, i)] - h[at(i - 1, i - 1)]).abs();
            let (aa, bb) = (h[at(i, i)].abs().max(gap), h[at(i, i)].abs().min(gap));
            let s = aa + ab;
            if ba * (ab / s) <= (eps * (bb * (aa / s))).max(small) {
                h[at(i, i - 1)] = 0.0;
                return i;
            }
        }
    }
    istart
}

/// The two shifts of the next step: the trailing 2 × 2 block's eigenvalues (two real
/// ones replaced by the one nearer the last diagonal entry), or every tenth step an
/// exceptional pair.
fn shifts(h: &[f64], n: usize, istop: usize, k_defl: usize) -> (c64, c64) {
    let at = |i: usize, j: usize| h[i * n + j];
    let (s1, s2) = if k_defl % 10 == 0 {
        let mut s = at(istop - 1, istop - 2).abs();
        if istop > 2 {
            s += at(istop - 2, istop - 3).abs();
        }
        let a00 = 0.75 * s + at(istop - 1, istop - 1);
        eig22(a00, -0.4375 * s, s, a00)
    } else {
        eig22(
            at(istop - 2, istop - 2),
            at(istop - 2, istop - 1),
            at(istop - 1, istop - 2),
            at(istop - 1, istop - 1),
        )
    };
    if s1.im == 0.0 && s2.im == 0.0 {
        let last = at(istop - 1, istop - 1);
        if (s1.re - last).abs() <= (s2.re - last).abs() {
            return (s1, s1);
        }
        return (s2, s2);
    }
    (s1, s2)
}

/// Where the bulge starts: the lowest row above which two consecutive subdiagonal
/// entries are small enough for the step to begin there.
fn bulge_start(
    h: &[f64],
    n: usize,
    istart: usize,
    istop: usize,
    s1: c64,
    s2: c64,
    eps: f64,
) -> usize {
    let at = |i: usize, j: usize| h[i * n + j];
    if istart + 3 >= istop {
        return istart;
    }
    for i in (istart + 1..istop - 2).rev() {
        let mut v = shift_column(h, n, i, 3, s1, s2);
        let mut head = v[0];
        let t1 = householder(&mut head, &mut v[1..3]);
        let refsum = t1 * at(i, i - 1) + v[1] * at(i + 1, i - 1);
        if (at(i + 1, i - 1) - refsum * v[1]).abs() + (refsum * v[2]).abs()
            <= eps * (at(i, i - 1).abs() + at(i, i + 1).abs() + at(i + 1, i + 2).abs())
        {
            return i;
        }
    }
    istart
}

/// One double-shift step: the bulge introduced at `first` and chased to `istop`.
fn chase(h: &mut [f64], n: usize, istart: usize, istop: usize, first: usize, s1: c64, s2: c64) {
    let at = |i: usize, j: usize| i * n + j;
    for i in first..istop - 1 {
        let nr = 3.min(istop - i);
        let mut v = [0.0; 3];
        let t1 = if i == first {
            v = shift_column(h, n, i, nr, s1, s2);
            let mut beta = v[0];
            let t1 = householder(&mut beta, &mut v[1..nr]);
            if i > istart {
                h[at(i, i - 1)] *= 1.0 - t1;
            }
            t1
        } else {
            for (r, vr) in v.iter_mut().enumerate().take(nr) {
                *vr = h[at(i + r, i - 1)];
            }
            let mut beta = v[0];
            let t1 = householder(&mut beta, &mut v[1..nr]);
            h[at(i, i - 1)] = beta;
            for r in 1..nr {
                h[at(i + r, i - 1)] = 0.0;
            }
            t1
        };
        let (t2, t3) = (t1 * v[1], t1 * v[2]);
        if nr == 3 {
            reflect_rows3(h, n, i, i..istop, [t1, t2, t3], [v[1], v[2]]);
            for row in h[istart * n..(i + 4).min(istop) * n].chunks_exact_mut(n) {
                let x = &mut row[i..i + 3];
                let sum = x[0] + v[1] * x[1] + v[2] * x[2];
                x[0] -= sum * t1;
                x[1] -= sum * t2;
                x[2] -= sum * t3;
            }
        } else {
            let (top, rest) = h[i * n..].split_at_mut(n);
            for (a, b) in top[i..istop].iter_mut().zip(&mut rest[i..istop]) {
                let sum = *a + v[1] * *b;
                *a -= sum * t1;
                *b -= sum * t2;
            }
            for row in h[istart * n..(i + 3).min(istop) * n].chunks_exact_mut(n) {
                let sum = row[i] + v[1] * row[i + 1];
                row[i] -= sum * t1;
                row[i + 1] -= sum * t2;
            }
        }
    }
}

/// The reflection `I − t v vᵀ` (`v = (1, v₁, v₂)`, `t·v` given) applied from the left
/// to rows `i..i+3` of `h` over `columns`.
fn reflect_rows3(
    h: &mut [f64],
    n: usize,
    i: usize,
    columns: std::ops::Range<usize>,
    [t1, t2, t3]: [f64; 3],
    [v2, v3]: [f64; 2],
) {
    let (r0, rest) = h[i * n..].split_at_mut(n);
    let (r1, r2) = rest.split_at_mut(n);
    let rows = r0[columns.clone()]
        .iter_mut()
        .zip(&mut r1[columns.clone()])
        .zip(&mut r2[columns]);
    for ((a, b), c) in rows {
        let sum = *a + v2 * *b + v3 * *c;
        *a -= sum * t1;
        *b -= sum * t2;
        *c -= sum * t3;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::DenseSolveCore;
    use faer::Mat;
    use rand::{Rng, SeedableRng};

    /// Sorted for comparison (the two solvers may order the eigenvalues differently).
    fn sorted(mut values: Vec<c64>) -> Vec<c64> {
        values.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        values
    }

    /// The eigenvalues against faer's full eigendecomposition (an independent
    /// implementation: blocked Hessenberg, Schur form with vectors) on random matrices
    /// of every size the sweep uses, on matrices with a known spectrum (a similarity of
    /// a block diagonal of rotations scaled to damped poles, real poles and a repeated
    /// one) and on degenerate ones.
    #[test]
    fn eigenvalues_match_a_full_eigendecomposition() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let check = |a: &Mat<f64>, tolerance: f64| {
            let n = a.nrows();
            let ours = Hessenberg::of(n, |i, j| a[(i, j)])
                .eigenvalues()
                .expect("converges");
            let theirs: Vec<c64> = a.eigenvalues().expect("faer converges");
            let scale = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .map(|(i, j)| a[(i, j)].abs())
                .fold(1e-300, f64::max);
            for (x, y) in sorted(ours).iter().zip(sorted(theirs)) {
                assert!(
                    (x - y).norm() <= tolerance * scale,
                    "n {n}: {x} against {y}"
                );
            }
        };
        for n in 1..=82 {
            let a = Mat::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5);
            check(&a, 1e-11);
        }
        for n in [4, 10, 46, 80] {
            // Known spectrum: poles r e^{±iθ} and reals, through a random similarity.
            let mut d = Mat::<f64>::zeros(n, n);
            let mut known = Vec::new();
            let mut k = 0;
            while k + 1 < n {
                let (r, theta) = (0.9 + 0.09 * rng.random::<f64>(), 3.0 * rng.random::<f64>());
                let (c, s) = (r * theta.cos(), r * theta.sin());
                (d[(k, k)], d[(k, k + 1)], d[(k + 1, k)], d[(k + 1, k + 1)]) = (c, -s, s, c);
                known.extend([c64::new(c, s), c64::new(c, -s)]);
                k += 2;
            }
            if k < n {
                d[(k, k)] = 0.5;
                known.push(c64::new(0.5, 0.0));
            }
            let t = Mat::from_fn(n, n, |i, j| {
                f64::from(u8::from(i == j)) + 0.3 * (rng.random::<f64>() - 0.5)
            });
            let a = &t * &d * t.partial_piv_lu().inverse();
            let ours = Hessenberg::of(n, |i, j| a[(i, j)])
                .eigenvalues()
                .expect("converges");
            for (x, y) in sorted(ours).iter().zip(sorted(known)) {
                assert!((x - y).norm() < 1e-9, "n {n}: {x} against {y}");
            }
        }
        check(&Mat::zeros(5, 5), 0.0);
        check(&Mat::identity(6, 6), 1e-15);
        // A Jordan-like upper triangle and a permutation (eigenvalues on the unit circle).
        check(
            &Mat::from_fn(7, 7, |i, j| f64::from(u8::from(j >= i))),
            1e-2,
        );
        check(
            &Mat::from_fn(9, 9, |i, j| f64::from(u8::from(j == (i + 1) % 9))),
            1e-12,
        );
    }

    /// Right and left eigenvectors: `‖(A − λ)ψ‖` and `‖wᵀ(A − λ)‖` at round-off, mapped
    /// back through `Q`.
    #[test]
    fn eigenvectors_are_null_vectors_of_the_shifted_matrix() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let n = 30;
        let a = Mat::from_fn(n, n, |_, _| rng.random::<f64>() - 0.5);
        let hessenberg = Hessenberg::of(n, |i, j| a[(i, j)]);
        for lambda in hessenberg.eigenvalues().unwrap() {
            let (x, y) = hessenberg.eigenvectors(lambda);
            // Back to A's coordinates: Q v, the reflections applied in reverse order.
            let back = |v: &[c64]| {
                let mut v = v.to_vec();
                for (k, (t, tail)) in hessenberg.reflectors.iter().enumerate().rev() {
                    let s = v[k + 1]
                        + tail
                            .iter()
                            .zip(&v[k + 2..])
                            .map(|(t, x)| x * t)
                            .sum::<c64>();
                    let f = s * *t;
                    v[k + 1] -= f;
                    v[k + 2..]
                        .iter_mut()
                        .zip(tail)
                        .for_each(|(x, t)| *x -= f * t);
                }
                v
            };
            let (psi, w) = (back(&x), back(&y));
            let norm = |v: &[c64]| v.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt();
            let right: Vec<c64> = (0..n)
                .map(|i| (0..n).map(|j| psi[j] * a[(i, j)]).sum::<c64>() - psi[i] * lambda)
                .collect();
            let left: Vec<c64> = (0..n)
                .map(|j| (0..n).map(|i| w[i] * a[(i, j)]).sum::<c64>() - w[j] * lambda)
                .collect();
            assert!(
                norm(&right) < 1e-12 * norm(&psi),
                "{lambda}: {}",
                norm(&right)
            );
            assert!(norm(&left) < 1e-12 * norm(&w), "{lambda}: {}", norm(&left));
        }
    }
}
