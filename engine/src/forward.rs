//! The forward pass of one chunk of groups (eq. 2-30) on a preallocated [`Scratch`].
//!
//! Layouts (g groups in the chunk): node rows are `(group, step, node)`; H~ is one matrix of
//! `g * L` rows of `N * C_h` floats, the `g * T` history rows first, then the `g * F`
//! future-guided rows, so both encoders write their part in place and eq. 19's concatenation
//! costs nothing; decoder rows are `(group, pass, step)` with pass 0 the fused trajectory.
//! Inside the DGCN only present nodes have rows (`(group, step, present node)`, see
//! [`StepNodes`]): an absent node's row is zero in every layer, so it is skipped, not computed.

use lanecast_model::config::{CONTINUOUS_FEATURES, IN_FEATURES, N_NODES};
use lanecast_model::fusion::M_CHANNELS;
use lanecast_model::graph::{dynamic_adjacency, supports_into, Adj};
use lanecast_model::roughness::history_roughness;
use lanecast_model::NodeState;

use crate::kernels::{
    DiffuseArgs, Epilogue, GemmArgs, GruArgs, GruPacking, Isa, LmulArgs, StepNodes, GRU_UNITS,
};
use crate::network::{Network, PASSES};
use crate::packed::{pack_rows_into, packed_len, Buf, Linear};
use crate::session::{OutView, Staged};

const N: usize = N_NODES;

/// Every intermediate buffer of a chunk of up to `cap` groups, allocated once.
#[derive(Debug)]
pub(crate) struct Scratch {
    cap: usize,
    sup: Buf,
    x: Buf,
    diffused_x: Buf,
    stacked: Buf,
    ha: Buf,
    hb: Buf,
    hc: Buf,
    htil: Buf,
    v: Buf,
    projh: Buf,
    o: Buf,
    hm: Buf,
    head_h: Buf,
    lat: Buf,
    lon: Buf,
    states: Buf,
    w_hid0: Buf,
    packed_projh: Buf,
    e: Buf,
    xp: Buf,
    hh: Buf,
    hout: Buf,
    d2h: Buf,
    raw: Buf,
    nodes: Vec<StepNodes>,
    rows: usize,
    /// The column ranges of H~ of the nodes present somewhere in the chunk (the others are zero).
    node_runs: Vec<[usize; 2]>,
    present_now: Vec<[bool; N]>,
    now: Vec<[NodeState; N]>,
    target_vel: Vec<[f32; 2]>,
    m0: Vec<[f32; M_CHANNELS]>,
}

impl Scratch {
    pub(crate) fn new(net: &Network, cap: usize) -> Self {
        let c = &net.cfg;
        let (t, f, l, s, ch) = (c.t_hist, c.f_fut, c.encoded_len(), c.n_supports(), c.dgcn_hidden);
        let rows = cap * PASSES * f;
        let b = Buf::zeros;
        Self {
            cap,
            sup: b(cap * t * s * N * N),
            x: b(cap * t * N * c.in_features()),
            diffused_x: b(cap * t * N * stacked_ld(s * c.in_features())),
            stacked: b(cap * t * N * stacked_ld(s * ch)),
            ha: b(cap * t * N * ch),
            hb: b(cap * t * N * ch),
            hc: b(cap * t * N * ch),
            htil: b(cap * l * N * ch),
            v: b(cap * l * c.mlp_v),
            projh: b(cap * l * c.mlp_d1),
            o: b(cap * f * c.mlp_v),
            hm: b(cap * f * c.mlp_o),
            head_h: b(cap * f * c.lat_mlp.max(c.lon_mlp)),
            lat: b(cap * f * 3),
            lon: b(cap * f * 3),
            states: b(cap * f * N * CONTINUOUS_FEATURES),
            w_hid0: b(f * l),
            packed_projh: b(packed_len(l, c.mlp_d1)),
            e: b(rows * c.mlp_d1),
            xp: b(cap * PASSES * net.gru_ih.n),
            hh: b(if net.isa.gru_packing() == GruPacking::Panels { cap * PASSES * net.gru_ih.n } else { 0 }),
            hout: b(rows * net.gru_blocks * GRU_UNITS),
            d2h: b(rows * c.mlp_d2),
            raw: b(rows * 5),
            nodes: vec![StepNodes::default(); cap * t],
            rows: 0,
            node_runs: Vec::with_capacity(N),
            present_now: vec![[false; N]; cap],
            now: vec![[NodeState::default(); N]; cap],
            target_vel: vec![[0.0; 2]; cap],
            m0: vec![[0.0; M_CHANNELS]; f],
        }
    }

    pub(crate) fn capacity(&self) -> usize {
        self.cap
    }
}

// The BLAS shape of a GEMM call (sizes, pointers and strides); a struct would only rename them.
#[allow(clippy::too_many_arguments)]
fn gemm(isa: Isa, m: usize, a: *const f32, lda: usize, lin: &Linear, c: *mut f32, ldc: usize, ep: Epilogue) {
    gemm_k_runs(isa, m, a, lda, lin, c, ldc, ep, None);
}

/// [`gemm`] over the K ranges `k_runs` only (None: all of K).
#[allow(clippy::too_many_arguments)]
fn gemm_k_runs(
    isa: Isa,
    m: usize,
    a: *const f32,
    lda: usize,
    lin: &Linear,
    c: *mut f32,
    ldc: usize,
    ep: Epilogue,
    k_runs: Option<&[[usize; 2]]>,
) {
    let (k_runs, k_run_count) = k_runs.map_or((std::ptr::null(), 0), |r| (r.as_ptr(), r.len()));
    let args = GemmArgs { m, k: lin.k, n: lin.n, a, lda, b: lin.w.ptr(), c, ldc, ep, k_runs, k_run_count };
    // SAFETY: every caller passes buffers of the Scratch sized for these shapes in `new`.
    unsafe { isa.gemm(&args) }
}

/// The H~ column ranges `[start, len]` of the nodes in `any` (`ch` columns each), adjacent
/// nodes merged.
fn column_runs(any: &[bool; N], ch: usize, runs: &mut Vec<[usize; 2]>) {
    runs.clear();
    for n in (0..N).filter(|&n| any[n]) {
        match runs.last_mut() {
            Some(run) if run[0] + run[1] == n * ch => run[1] += ch,
            _ => runs.push([n * ch, ch]),
        }
    }
}

/// The row stride of the stacked DGCN input for rows of `width` floats: whole cache lines, and
/// an odd number of them, so that the 12 rows a GEMM tile reads do not share an L1 set (at
/// the paper preset's 1,024 floats they were 4 KiB apart: 12 lines for an 8-way set).
fn stacked_ld(width: usize) -> usize {
    let lines = width.div_ceil(16);
    (lines + 1 - lines % 2) * 16
}

fn with_bias(lin: &Linear, relu: bool) -> Epilogue {
    Epilogue { bias: lin.bias_ptr(), relu, ..Epilogue::NONE }
}

impl Network {
    /// Runs groups `first..first + g` of `staged` and writes their answers to `out[0..g]`.
    /// Without `graph`, the adjacency work (supports, interactions) is skipped and the supports
    /// of the previous chunk are reused: the region ONNX Runtime is timed on (benchmarks only).
    pub(crate) fn run_chunk(
        &self,
        s: &mut Scratch,
        staged: &Staged,
        first: usize,
        g: usize,
        out: &mut OutView,
        graph: bool,
    ) {
        debug_assert!(g <= s.cap && g > 0);
        self.prepare(s, staged, first, g, out, graph);
        self.encoders(s, g);
        if self.future.is_some() {
            self.future_states(s, g, out, graph);
        }
        self.intention(s, g, out);
        self.decoder(s, staged, first, g, out);
    }

    /// Features of the present nodes (normalised, compact rows), supports of every step and the
    /// current interactions.
    fn prepare(
        &self,
        s: &mut Scratch,
        staged: &Staged,
        first: usize,
        g: usize,
        out: &mut OutView,
        graph: bool,
    ) {
        let c = &self.cfg;
        let (t, ns) = (c.t_hist, c.n_supports());
        let mean = &self.stats.mean;
        let x = s.x.as_mut_slice();
        let sup = s.sup.as_mut_slice();
        let (mut rows, mut any) = (0, [false; N]);
        let width = c.in_features();
        for b in 0..g {
            let hist = staged.history(first + b);
            let rough = c.roughness_input.then(|| history_roughness(hist));
            for (step, nodes) in hist.iter().enumerate() {
                let mut sn = StepNodes { start: rows, ..StepNodes::default() };
                for (n, node) in nodes.iter().enumerate().filter(|(_, node)| node.present) {
                    let feats = lanecast_model::batch::node_features(node);
                    let row = &mut x[rows as usize * width..][..width];
                    for (k, v) in row[..IN_FEATURES].iter_mut().enumerate() {
                        *v = (feats[k] - mean[k]) * (1.0 / self.stats.std[k]);
                    }
                    if let Some(r) = rough {
                        row[IN_FEATURES] = r[n];
                    }
                    sn.nodes[sn.count as usize] = n as u8;
                    sn.count += 1;
                    rows += 1;
                    any[n] = true;
                }
                s.nodes[b * t + step] = sn;
                let present = nodes.map(|n| n.present);
                if step == t - 1 {
                    s.present_now[b] = present;
                    s.now[b] = *nodes;
                    s.target_vel[b] = [nodes[0].vel.x, nodes[0].vel.y];
                }
                if !graph {
                    continue;
                }
                let a = dynamic_adjacency(c, nodes);
                let off = (b * t + step) * ns * N * N;
                // SAFETY: `Adj` is `[[f32; N]; N]`, plain f32s with f32 alignment, and the
                // region holds exactly `ns` of them.
                let dst = unsafe {
                    std::slice::from_raw_parts_mut(sup[off..off + ns * N * N].as_mut_ptr().cast::<Adj>(), ns)
                };
                supports_into(c, &a, &present, dst);
                if step == t - 1 {
                    out.interaction_history[b] = a;
                }
            }
        }
        s.rows = rows as usize;
        column_runs(&any, c.dgcn_hidden, &mut s.node_runs);
    }

    /// The diffusion of eq. 13 on the present nodes' rows: `h` by every support, into the
    /// stacked layout `out` (rows of `stacked_ld(supports * c_in)`).
    fn diffuse(&self, s: &Scratch, steps: usize, h: *const f32, c_in: usize, out: *mut f32) {
        let ns = self.cfg.n_supports();
        let d = DiffuseArgs {
            steps,
            supports: ns,
            sup: s.sup.ptr(),
            nodes: s.nodes.as_ptr(),
            h,
            ld_h: c_in,
            c: c_in,
            out,
            ld_out: stacked_ld(ns * c_in),
        };
        // SAFETY: Scratch buffers sized in `new` for `steps <= cap * T`, and `s.rows` rows.
        unsafe { self.isa.diffuse(&d) };
    }

    /// The matmul of eq. 13 with all Theta, on the stacked rows `stacked` of inputs `c_in` wide.
    fn dgcn_product(
        &self,
        s: &Scratch,
        stacked: *const f32,
        c_in: usize,
        lin: &Linear,
        out: *mut f32,
        ep: Epilogue,
    ) {
        let ld = stacked_ld(self.cfg.n_supports() * c_in);
        gemm(self.isa, s.rows, stacked, ld, lin, out, self.cfg.dgcn_hidden, ep);
    }

    /// Eq. 14-16 on the features of the chunk, whose diffusion is in `s.diffused_x`: writes the
    /// output to `dst` in `(group, step)` rows of `N * C_h`, absent nodes zero.
    fn dgcn_stack(&self, s: &mut Scratch, g: usize, layers: &[Linear; 3], dst: *mut f32) {
        let steps = g * self.cfg.t_hist;
        let ch = self.cfg.dgcn_hidden;
        let (stacked, ha, hb, hc) = (s.stacked.mut_ptr(), s.ha.mut_ptr(), s.hb.mut_ptr(), s.hc.mut_ptr());
        self.dgcn_product(s, s.diffused_x.ptr(), self.cfg.in_features(), &layers[0], ha, Epilogue::NONE);
        let residual = Epilogue { relu: true, post: ha, post_ld: ch, ..Epilogue::NONE };
        self.diffuse(s, steps, ha, ch, stacked);
        self.dgcn_product(s, stacked, ch, &layers[1], hb, residual);
        self.diffuse(s, steps, hb, ch, stacked);
        self.dgcn_product(s, stacked, ch, &layers[2], hc, Epilogue::NONE);
        // SAFETY: dst holds `steps` rows of N * C_h, disjoint from hc (which holds s.rows rows).
        let dst = unsafe { std::slice::from_raw_parts_mut(dst, steps * N * ch) };
        let hc = s.hc.as_slice();
        for (row, sn) in dst.chunks_exact_mut(N * ch).zip(&s.nodes[..steps]) {
            row.fill(0.0);
            for (i, &n) in sn.nodes[..sn.count as usize].iter().enumerate() {
                let src = (sn.start as usize + i) * ch;
                row[usize::from(n) * ch..][..ch].copy_from_slice(&hc[src..src + ch]);
            }
        }
    }

    /// Eq. 17-19: the history encoder writes H~'s first g*T rows, the future-guided encoder
    /// (DGCN, time map T -> F, masked by presence at T) the g*F rows after them.
    fn encoders(&self, s: &mut Scratch, g: usize) {
        let c = &self.cfg;
        let (t, f, nch) = (c.t_hist, c.f_fut, N * c.dgcn_hidden);
        let htil = s.htil.mut_ptr();
        // Both encoders diffuse the same features by the same supports: once is enough.
        let diffused_x = s.diffused_x.mut_ptr();
        self.diffuse(s, g * t, s.x.ptr(), c.in_features(), diffused_x);
        self.dgcn_stack(s, g, &self.hist, htil);
        let Some(fw) = &self.future else { return };
        // ha is free once the stack's last layer has run: it takes the full-layout output.
        let ha = s.ha.mut_ptr();
        self.dgcn_stack(s, g, &fw.dgcn, ha);
        for b in 0..g {
            // SAFETY: H~ holds g*(T+F) rows of N*C_h; ha holds g*T rows.
            let dst = unsafe { htil.add((g * t + b * f) * nch) };
            let args = LmulArgs {
                m: f,
                k: t,
                w: fw.time_map.w.as_ptr(),
                bias: fw.time_map.b.as_ptr(),
                x1: unsafe { ha.add(b * t * nch) },
                k1: t,
                x2: std::ptr::null(),
                ld_x: nch,
                width: nch,
                out: dst,
                ld_out: nch,
            };
            // SAFETY: as above.
            unsafe { self.isa.lmul(&args) };
            let htil = s.htil.as_mut_slice();
            for (n, on) in s.present_now[b].iter().enumerate() {
                if !on {
                    for fs in 0..f {
                        let row = (g * t + b * f + fs) * nch + n * c.dgcn_hidden;
                        htil[row..row + c.dgcn_hidden].fill(0.0);
                    }
                }
            }
        }
    }

    /// The future-state head on H~_F, de-normalised, and eq. 12 on those states (averaged).
    fn future_states(&self, s: &mut Scratch, g: usize, out: &mut OutView, graph: bool) {
        let Some(fw) = &self.future else { return };
        let c = &self.cfg;
        let (t, f, ch) = (c.t_hist, c.f_fut, c.dgcn_hidden);
        let a = unsafe { s.htil.ptr().add(g * t * N * ch) };
        let ep = with_bias(&fw.state_head, false);
        gemm(self.isa, g * f * N, a, ch, &fw.state_head, s.states.mut_ptr(), CONTINUOUS_FEATURES, ep);
        let std: [f32; 4] = std::array::from_fn(|k| 1.0 / (1.0 / self.stats.std[k]));
        let states = s.states.as_slice();
        for b in 0..g {
            let now = &s.now[b];
            let mut acc = [[0f32; N]; N];
            for fs in 0..f {
                let mut nodes = *now;
                let dst = &mut out.future_states[b * f + fs];
                for (n, node) in nodes.iter_mut().enumerate() {
                    let v = &states[((b * f + fs) * N + n) * 4..][..4];
                    let st: [f32; 4] = std::array::from_fn(|k| v[k] * std[k] + self.stats.mean[k]);
                    dst[n] = st;
                    node.pos = glam::Vec2::new(st[0], st[1]);
                    node.vel = glam::Vec2::new(st[2], st[3]);
                }
                if !graph {
                    continue;
                }
                let adj = dynamic_adjacency(c, &nodes);
                for (ra, rb) in acc.iter_mut().zip(adj.iter()) {
                    for (x, y) in ra.iter_mut().zip(rb) {
                        *x += y / f as f32;
                    }
                }
            }
            out.interaction_future[b] = acc;
        }
    }

    /// Eq. 20-22: intention probabilities per future step, and the decoder's H~ projection.
    fn intention(&self, s: &mut Scratch, g: usize, out: &mut OutView) {
        let c = &self.cfg;
        let (t, f, l, nch) = (c.t_hist, c.f_fut, c.encoded_len(), N * c.dgcn_hidden);
        let isa = self.isa;
        let htil = s.htil.ptr();
        let runs = Some(&s.node_runs[..]);
        let v_ep = with_bias(&self.mlp_v, true);
        gemm_k_runs(isa, g * l, htil, nch, &self.mlp_v, s.v.mut_ptr(), c.mlp_v, v_ep, runs);
        gemm_k_runs(isa, g * l, htil, nch, &self.d1_h, s.projh.mut_ptr(), c.mlp_d1, Epilogue::NONE, runs);
        let dv = c.mlp_v;
        for b in 0..g {
            let v = s.v.ptr();
            let args = LmulArgs {
                m: f,
                k: l,
                w: self.mlp_o_time.w.as_ptr(),
                bias: self.mlp_o_time.b.as_ptr(),
                x1: unsafe { v.add(b * t * dv) },
                k1: t,
                x2: unsafe { v.add((g * t + b * (l - t)) * dv) },
                ld_x: dv,
                width: dv,
                out: unsafe { s.o.mut_ptr().add(b * f * dv) },
                ld_out: dv,
            };
            // SAFETY: v holds g*L rows of D_v (the future rows only when L > T); o holds g*F.
            unsafe { isa.lmul(&args) };
        }
        let (rows, d_o) = (g * f, c.mlp_o);
        let proj = &self.mlp_o_proj;
        gemm(isa, rows, s.o.ptr(), dv, proj, s.hm.mut_ptr(), d_o, with_bias(proj, true));
        for (head, dst) in [(&self.lat, s.lat.mut_ptr()), (&self.lon, s.lon.mut_ptr())] {
            let w = head[0].n;
            gemm(isa, rows, s.hm.ptr(), d_o, &head[0], s.head_h.mut_ptr(), w, with_bias(&head[0], true));
            gemm(isa, rows, s.head_h.ptr(), w, &head[1], dst, 3, with_bias(&head[1], false));
        }
        crate::network::softmax_in_place(&mut s.lat.as_mut_slice()[..rows * 3], 3);
        crate::network::softmax_in_place(&mut s.lon.as_mut_slice()[..rows * 3], 3);
        let (lat, lon) = (s.lat.as_slice(), s.lon.as_slice());
        for r in 0..rows {
            out.lateral[r].copy_from_slice(&lat[r * 3..r * 3 + 3]);
            out.longitudinal[r].copy_from_slice(&lon[r * 3..r * 3 + 3]);
        }
    }

    /// Eq. 23-30: fusion, MLP_D1, the GRU over all ten passes at once, MLP_D2 and the output
    /// transform; then the mode probabilities. The GRU's input projections are made a step at a
    /// time, just before the step reads them: a buffer of 4 x 10 x 192 floats at 4 groups of the
    /// small preset instead of 4 x 250 x 192 (768 KB of each thread's scratch), at the same speed.
    fn decoder(&self, s: &mut Scratch, staged: &Staged, first: usize, g: usize, out: &mut OutView) {
        let c = &self.cfg;
        let (f, d1) = (c.f_fut, c.mlp_d1);
        for b in 0..g {
            self.embed_group(s, staged, first + b, b, g, out);
        }
        let isa = self.isa;
        let (rows, seqs) = (g * PASSES * f, g * PASSES);
        let xpw = self.gru_ih.n;
        let gp = self.gru_blocks * GRU_UNITS;
        let (hout, xp, e) = (s.hout.mut_ptr(), s.xp.mut_ptr(), s.e.ptr());
        for step in 0..f {
            // SAFETY: e holds `rows` rows of D1 (sequence-major, F steps each); xp `seqs` rows.
            let e_step = unsafe { e.add(step * d1) };
            gemm(isa, seqs, e_step, f * d1, &self.gru_ih, xp, xpw, with_bias(&self.gru_ih, false));
            let args = GruArgs {
                rows: g * PASSES,
                hidden: c.gru_hidden,
                blocks: self.gru_blocks,
                h_prev: if step == 0 { std::ptr::null() } else { unsafe { hout.add((step - 1) * gp) } },
                ld_h: f * gp,
                xp,
                xp_ld: xpw,
                w: self.gru_hh.ptr(),
                hh: s.hh.mut_ptr(),
                b_hn: self.gru_b_hn.ptr(),
                h_out: unsafe { hout.add(step * gp) },
            };
            // SAFETY: hout holds `rows` rows of its width (sequence-major, F steps each).
            unsafe { isa.gru_step(&args) };
        }
        let d2 = &self.d2;
        gemm(isa, rows, s.hout.ptr(), gp, &d2[0], s.d2h.mut_ptr(), c.mlp_d2, with_bias(&d2[0], true));
        gemm(isa, rows, s.d2h.ptr(), c.mlp_d2, &d2[1], s.raw.mut_ptr(), 5, with_bias(&d2[1], false));
        self.gaussians(s, g, out);
    }

    /// M of the fused pass, the MLP_D1 addends of every pass, and e = relu(W_hid H~ W1_h^T + addend).
    fn embed_group(&self, s: &mut Scratch, staged: &Staged, gi: usize, b: usize, g: usize, out: &OutView) {
        let c = &self.cfg;
        let (t, f, l, d1) = (c.t_hist, c.f_fut, c.encoded_len(), c.mlp_d1);
        for fs in 0..f {
            let (lat, lon) = (out.lateral[b * f + fs], out.longitudinal[b * f + fs]);
            let pred = [lat[0], lat[1], lat[2], lon[0], lon[1], lon[2]];
            s.m0[fs] = match staged.intention_override(gi) {
                Some(o) => std::array::from_fn(|m| pred[m] + (o[fs][m] - pred[m])),
                None => pred,
            };
        }
        let e = &mut s.e.as_mut_slice()[b * PASSES * f * d1..(b + 1) * PASSES * f * d1];
        for fs in 0..f {
            let m = &s.m0[fs];
            for (o, v) in e[fs * d1..(fs + 1) * d1].iter_mut().enumerate() {
                let w = &self.d1_m[o * M_CHANNELS..(o + 1) * M_CHANNELS];
                let pm: f32 = (0..M_CHANNELS).map(|k| m[k] * w[k]).sum();
                *v = pm + self.d1_b[o];
            }
        }
        for mode in 0..PASSES - 1 {
            let add = &self.mode_addend[mode * d1..(mode + 1) * d1];
            for fs in 0..f {
                let row = ((mode + 1) * f + fs) * d1;
                e[row..row + d1].copy_from_slice(add);
            }
        }
        let projh = s.projh.as_slice();
        let lrow = |li: usize| if li < t { b * t + li } else { g * t + b * (l - t) + (li - t) };
        let Some(fusion) = &self.fusion else {
            for o in 0..d1 {
                let sum: f32 = (0..l).map(|li| projh[lrow(li) * d1 + o]).sum();
                let v = sum / l as f32;
                for row in e.chunks_exact_mut(d1) {
                    row[o] = (row[o] + v).max(0.0);
                }
            }
            return;
        };
        pack_rows_into(s.packed_projh.as_mut_slice(), l, d1, |li| &projh[lrow(li) * d1..][..d1]);
        let w0 = s.w_hid0.as_mut_slice();
        for fs in 0..f {
            // Channel by channel over the whole row (contiguous, so vectorised): the same sums.
            let row = &mut w0[fs * l..(fs + 1) * l];
            row.fill(0.0);
            for (k, m) in s.m0[fs].iter().enumerate() {
                let w = &fusion.w_map_t[(fs * M_CHANNELS + k) * l..][..l];
                row.iter_mut().zip(w).for_each(|(v, w)| *v += w * m);
            }
        }
        // SAFETY: w_hid0 holds F rows of L.
        unsafe { self.isa.softmax_rows(s.w_hid0.mut_ptr(), f, l, l) };
        let packed = Linear { w: std::mem::take(&mut s.packed_projh), bias: Buf::default(), k: l, n: d1 };
        let e_ptr = unsafe { s.e.mut_ptr().add(b * PASSES * f * d1) };
        let acc = Epilogue { pre: e_ptr, pre_ld: d1, relu: true, ..Epilogue::NONE };
        gemm(self.isa, f, s.w_hid0.ptr(), l, &packed, e_ptr, d1, acc);
        let modes_e = unsafe { e_ptr.add(f * d1) };
        let acc = Epilogue { pre: modes_e, ..acc };
        gemm(self.isa, (PASSES - 1) * f, fusion.mode_w_hid.ptr(), l, &packed, modes_e, d1, acc);
        s.packed_projh = packed.w;
    }

    /// Eq. 30: mu (+ the constant-velocity prior), sigma = exp(clamped log-sigma), rho = 0.99 tanh;
    /// and the mode probabilities.
    fn gaussians(&self, s: &Scratch, g: usize, out: &mut OutView) {
        let c = &self.cfg;
        let f = c.f_fut;
        let raw = s.raw.as_slice();
        let (lo, hi) = (c.log_sigma_min, c.log_sigma_max);
        for b in 0..g {
            let vel = s.target_vel[b];
            for p in 0..PASSES {
                for fs in 0..f {
                    let r = &raw[((b * PASSES + p) * f + fs) * 5..][..5];
                    let (cx, cy) = if c.cv_residual {
                        let tau = (fs + 1) as f32 * c.dt;
                        (vel[0] * tau, vel[1] * tau)
                    } else {
                        (0.0, 0.0)
                    };
                    let sig = 1.0 / ((-(r[4] * 2.0)).exp() + 1.0);
                    let rho = (sig * 2.0 - 1.0) * 0.99;
                    out.passes[(b * PASSES + p) * f + fs] =
                        [r[0] + cx, r[1] + cy, r[2].clamp(lo, hi).exp(), r[3].clamp(lo, hi).exp(), rho];
                }
            }
            let (lat, lon) = (&out.lateral[b * f..(b + 1) * f], &out.longitudinal[b * f..(b + 1) * f]);
            out.mode_probability[b] =
                std::array::from_fn(|mi| lanecast_model::model::mode_probability(lat, lon, mi / 3, mi % 3));
        }
    }
}
