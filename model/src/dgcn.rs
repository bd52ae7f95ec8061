//! Diffusion graph convolution (eq. 13) and the three-layer DGCN stack (eq. 14-16).

use candle_core::{Module, Tensor};
use candle_nn::{linear_no_bias, Linear, VarBuilder};

use crate::error::Result;

/// One DGCN layer: `theta` is the (C_out, S*C_in) matrix that stacks every Theta_{f,l}^k and
/// Theta_{b,l}^k of eq. 13 along its input axis (support-major: column s*C_in + c).
#[derive(Debug, Clone)]
pub struct DgcnLayer {
    theta: Linear,
    n_supports: usize,
}

impl DgcnLayer {
    /// Creates the layer (`<prefix>.theta.weight`, no bias as in eq. 13).
    pub fn new(c_in: usize, c_out: usize, n_supports: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self { theta: linear_no_bias(n_supports * c_in, c_out, vb.pp("theta"))?, n_supports })
    }

    /// Eq. 13: H_{l+1} = sum_k T_k(A_f) H Theta_f^k + T_k(A_b) H Theta_b^k, as one fused matmul.
    ///
    /// `h` is (B, T, N, C); `supports` is (B*T, S*N, N) (the S support matrices of each step
    /// stacked row-wise). One batched matmul diffuses H by all supports at once, the S diffused
    /// copies are concatenated along the channel axis, and one (B*T*N, S*C) x (S*C, C_out)
    /// matmul applies every Theta.
    pub fn forward(&self, h: &Tensor, supports: &Tensor) -> Result<Tensor> {
        let (b, t, n, c) = h.dims4()?;
        let s = self.n_supports;
        let diffused = supports.matmul(&h.reshape((b * t, n, c))?)?; // (B*T, S*N, C)
        let stacked =
            diffused.reshape((b * t, s, n, c))?.transpose(1, 2)?.contiguous()?.reshape((b * t * n, s * c))?;
        Ok(self.theta.forward(&stacked)?.reshape((b, t, n, ()))?)
    }
}

/// Three DGCN layers with the residual of eq. 14-16.
#[derive(Debug, Clone)]
pub struct DgcnStack {
    layers: [DgcnLayer; 3],
}

impl DgcnStack {
    /// Creates `<prefix>.layers.{0,1,2}`: C_in -> C_h -> C_h -> C_h.
    pub fn new(c_in: usize, c_h: usize, n_supports: usize, vb: VarBuilder) -> Result<Self> {
        let vb = vb.pp("layers");
        Ok(Self {
            layers: [
                DgcnLayer::new(c_in, c_h, n_supports, vb.pp("0"))?,
                DgcnLayer::new(c_h, c_h, n_supports, vb.pp("1"))?,
                DgcnLayer::new(c_h, c_h, n_supports, vb.pp("2"))?,
            ],
        })
    }

    /// Eq. 14-16: H_1 = DGCN_1(X), H_2 = relu(DGCN_2(H_1)) + H_1, H_o = DGCN_3(H_2).
    pub fn forward(&self, x: &Tensor, supports: &Tensor) -> Result<Tensor> {
        let h1 = self.layers[0].forward(x, supports)?;
        let h2 = (self.layers[1].forward(&h1, supports)?.relu()? + &h1)?;
        self.layers[2].forward(&h2, supports)
    }
}
