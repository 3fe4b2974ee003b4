//! Small fixed-size vector helpers on `[f64; D]`.

pub type Vector<const D: usize> = [f64; D];

#[inline(always)]
pub fn sub<const D: usize>(a: &Vector<D>, b: &Vector<D>) -> Vector<D> {
    let mut c = [0.0; D];
    for k in 0..D {
        c[k] = a[k] - b[k];
    }
    c
}

#[inline(always)]
pub fn dot<const D: usize>(a: &Vector<D>, b: &Vector<D>) -> f64 {
    let mut s = 0.0;
    for k in 0..D {
        s += a[k] * b[k];
    }
    s
}

#[inline(always)]
pub fn norm2<const D: usize>(a: &Vector<D>) -> f64 {
    dot(a, a)
}

/// `a + s * b`
#[inline(always)]
pub fn axpy<const D: usize>(a: &Vector<D>, s: f64, b: &Vector<D>) -> Vector<D> {
    let mut c = *a;
    for k in 0..D {
        c[k] += s * b[k];
    }
    c
}
