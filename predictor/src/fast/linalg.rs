//! Strided matrix views, the one GEMM call, and the element-wise activation.

/// LeakyReLU slope of every layer.
pub(super) const SLOPE: f32 = 0.01;

/// A row-major matrix view with explicit strides.
#[derive(Clone, Copy)]
pub(super) struct Mat<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a> Mat<'a> {
    /// A row-major `rows × cols` view whose rows start `rs` apart.
    pub(super) fn strided(data: &'a [f32], rows: usize, cols: usize, rs: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            rs,
            cs: 1,
        }
    }

    /// A dense row-major `rows × cols` view.
    pub(super) fn rm(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    fn fits(&self) -> bool {
        self.rows == 0
            || self.cols == 0
            || (self.rows - 1) * self.rs + (self.cols - 1) * self.cs < self.data.len()
    }
}

/// `c[m×n]` (row-major, rows `c_rs` apart) = a · b.
pub(super) fn matmul(c: &mut [f32], c_rs: usize, a: Mat<'_>, b: Mat<'_>) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert!(
        b.rows == k
            && a.fits()
            && b.fits()
            && c_rs >= n
            && (m == 0 || n == 0 || (m - 1) * c_rs + n <= c.len()),
        "matmul shapes"
    );
    if m == 0 || n == 0 {
        return;
    }
    #[allow(unsafe_code)]
    // SAFETY: every index the kernel touches, (i·rs + j·cs) for i < rows, j < cols, was checked
    // above to lie inside the slices; `c` is exclusively borrowed and does not alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            c_rs as isize,
            false,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// LeakyReLU in place.
pub(super) fn leaky(x: &mut [f32]) {
    for v in x {
        if *v < 0.0 {
            *v *= SLOPE;
        }
    }
}
