# The RK4 integrator with forward sensitivities and the fused log-likelihood. This file is
# never imported: codegen._generate_source appends its text to the generated module, after
# the kernels it calls (value_kernel, jacobian_kernel, position_rates, sens_rhs and
# magnetometer), so that numba's disk cache is keyed on that one module, whose name hashes
# this file too (see codegen.py). Only the names defined above it are in scope here.
# ruff: noqa: F821

#: Status codes returned by the integrators (see engine.solver.STATUS_MESSAGES).
OK = 0
NONFINITE = 1
SLOW = 2
BETA_90 = 3
THETA_90 = 4
TUMBLING = 5


@nb.njit(cache=True)
def check_state(x, limits):
    """Status of a state: limits = [V_min, beta_max, theta_max, cos(alpha_t_max)]."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return NONFINITE
    if x[0] < limits[0]:
        return SLOW
    if abs(x[2]) > limits[1]:
        return BETA_90
    if abs(x[7]) > limits[2]:
        return THETA_90
    if math.cos(x[1]) * math.cos(x[2]) < limits[3]:
        return TUMBLING
    return OK


@nb.njit(cache=True)
def evaluate(x, W, k, mref, abar, active, sens, positions, S, C, dC, B, dB, f, Jx, JC, Sd):
    """f(x) and, with sens, the sensitivity derivative Sd = Jx S + [0 | Jp].

    f[9:12] (c.g. velocity) is computed only with positions; it is zero otherwise.
    """
    if positions:
        position_rates(x, f)
    if not sens:
        value_kernel(x, W, k, mref, abar, C, B, f)
        return
    jacobian_kernel(x, W, k, mref, abar, C, dC, B, dB, f, Jx, JC)
    sens_rhs(Jx, JC, B, active, S, Sd)


@nb.njit(cache=True)
def loglik_constant(nu):
    """Per-sample constant of the Gaussian (nu <= 0) or Student-t (nu > 0) log density."""
    if nu <= 0.0:
        return -0.5 * math.log(2.0 * math.pi)
    return math.lgamma(0.5 * (nu + 1.0)) - math.lgamma(0.5 * nu) - 0.5 * math.log(nu * math.pi)


@nb.njit(cache=True, inline="always")
def sample_loglik(y, mu, w, nu, lconst):
    """log density of one sample, its derivative w.r.t. the prediction mu and w.r.t. sigma.

    w = 1/sigma. Gaussian for nu <= 0, Student-t with nu degrees of freedom otherwise
    (robust to outliers such as sky-screen spikes).
    """
    r = (y - mu) * w
    if nu <= 0.0:
        return lconst - 0.5 * r * r + math.log(w), r * w, (r * r - 1.0) * w
    q = 1.0 + r * r / nu
    return (lconst - 0.5 * (nu + 1.0) * math.log(q) + math.log(w), (nu + 1.0) * r * w / (nu + r * r),
            ((nu + 1.0) * r * r / (nu + r * r) - 1.0) * w)


@nb.njit(cache=True, inline="always")
def hermite(th, h):
    """Cubic Hermite weights of (y0, h f0, y1, h f1) at fraction th of a step h."""
    th2 = th * th
    th3 = th2 * th
    return 2.0 * th3 - 3.0 * th2 + 1.0, (th3 - 2.0 * th2 + th) * h, -2.0 * th3 + 3.0 * th2, (th3 - th2) * h


@nb.njit(cache=True)
def _axpy(out, base, h, d):
    for i in range(out.shape[0]):
        out[i] = base[i] + h * d[i]


@nb.njit(cache=True)
def _axpy2(out, base, h, d):
    for i in range(out.shape[0]):
        for p in range(out.shape[1]):
            out[i, p] = base[i, p] + h * d[i, p]


@nb.njit(cache=True)
def integrate(x0, W, k, mref, abar, active, H, A, offset, t0, h, t_radar, t_mag, t_states,
              sens, limits, mode, y_radar, y_mag, w_radar, w_mag, nu,
              v_out, dv_out, m_out, dm_out, x_out, grad, dsig, status):
    """Fixed-step RK4 with forward sensitivities and cubic Hermite dense output.

    The sensitivities are integrated with the same RK4 stages as the states, so they are
    the exact derivatives of the discrete solution (and of its Hermite interpolant).

    mode 0 stores outputs (radar V, magnetometer in the trial's frame, their derivatives
    when sens, states at t_states); mode 1 returns the log-likelihood, Gaussian (nu <= 0)
    or Student-t (nu > 0), adds its gradient to grad (when sens) and its derivative with
    respect to each noise scale (radar, three magnetometer channels) to dsig, without
    storing outputs or sensitivities (w_* are 1/sigma; nan data are skipped).
    status[0] = code, status[1] = time of failure. Returns the log-likelihood (mode 1).
    """
    n_a = active.shape[0]
    n_p = N_DYN + n_a if sens else 0
    x = x0.copy()
    S = np.zeros((N_DYN, max(n_p, 1)))
    if sens:
        for i in range(N_DYN):
            S[i, i] = 1.0
    C = np.empty(N_C)
    dC = np.empty((N_C, 3))
    B = np.empty((N_C, N_T))
    dB = np.empty((N_C, N_T, 3))
    Jx = np.empty((N_DYN, N_DYN))
    JC = np.empty((N_DYN, N_C))
    positions = t_states.shape[0] > 0
    F = np.zeros(N_STATE)
    Sd = np.zeros_like(S)
    k2 = np.zeros(N_STATE)
    k3 = np.zeros(N_STATE)
    k4 = np.zeros(N_STATE)
    K2 = np.zeros_like(S)
    K3 = np.zeros_like(S)
    K4 = np.zeros_like(S)
    xs = np.empty(N_STATE)
    Ss = np.zeros_like(S)
    x1 = np.empty(N_STATE)
    S1 = np.zeros_like(S)
    F1 = np.zeros(N_STATE)
    Sd1 = np.zeros_like(S)
    xi = np.empty(N_STATE)
    hb = np.empty(3)
    dhb = np.empty((3, 3))
    dang = np.empty((3, max(n_p, 1)))
    ll = 0.0
    lconst = loglik_constant(nu)
    status[0] = OK
    status[1] = t0
    code = check_state(x, limits)
    if code != OK:
        status[0] = code
        return ll
    evaluate(x, W, k, mref, abar, active, sens, positions, S, C, dC, B, dB, F, Jx, JC, Sd)
    nr, nm, ns = t_radar.shape[0], t_mag.shape[0], t_states.shape[0]
    ir = 0
    im = 0
    js = 0
    n = 0
    half = 0.5 * h
    while ir < nr or im < nm or js < ns:
        tn = t0 + n * h
        t1 = t0 + (n + 1) * h
        _axpy(xs, x, half, F)
        if sens:
            _axpy2(Ss, S, half, Sd)
        evaluate(xs, W, k, mref, abar, active, sens, positions, Ss, C, dC, B, dB, k2, Jx, JC, K2)
        _axpy(xs, x, half, k2)
        if sens:
            _axpy2(Ss, S, half, K2)
        evaluate(xs, W, k, mref, abar, active, sens, positions, Ss, C, dC, B, dB, k3, Jx, JC, K3)
        _axpy(xs, x, h, k3)
        if sens:
            _axpy2(Ss, S, h, K3)
        evaluate(xs, W, k, mref, abar, active, sens, positions, Ss, C, dC, B, dB, k4, Jx, JC, K4)
        h6 = h / 6.0
        for i in range(N_STATE):
            x1[i] = x[i] + h6 * (F[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if sens:
            for i in range(N_DYN):
                for p in range(n_p):
                    S1[i, p] = S[i, p] + h6 * (Sd[i, p] + 2.0 * K2[i, p] + 2.0 * K3[i, p] + K4[i, p])
        code = check_state(x1, limits)
        if code != OK:
            status[0] = code
            status[1] = t1
            return ll
        evaluate(x1, W, k, mref, abar, active, sens, positions, S1, C, dC, B, dB, F1, Jx, JC, Sd1)

        # Dense output on [tn, t1].
        while ir < nr and t_radar[ir] <= t1:
            th = (t_radar[ir] - tn) / h
            c00, c10, c01, c11 = hermite(th, h)
            v = c00 * x[0] + c10 * F[0] + c01 * x1[0] + c11 * F1[0]
            if mode == 0:
                v_out[ir] = v
                if sens:
                    for p in range(n_p):
                        dv_out[ir, p] = c00 * S[0, p] + c10 * Sd[0, p] + c01 * S1[0, p] + c11 * Sd1[0, p]
            else:
                y = y_radar[ir]
                if math.isfinite(y):
                    lt, g, gs = sample_loglik(y, v, w_radar, nu, lconst)
                    ll += lt
                    dsig[0] += gs
                    if sens:
                        for p in range(n_p):
                            grad[p] += g * (c00 * S[0, p] + c10 * Sd[0, p] + c01 * S1[0, p] + c11 * Sd1[0, p])
            ir += 1
        while im < nm and t_mag[im] <= t1:
            th = (t_mag[im] - tn) / h
            c00, c10, c01, c11 = hermite(th, h)
            for i in range(6, 9):
                xi[i] = c00 * x[i] + c10 * F[i] + c01 * x1[i] + c11 * F1[i]
            magnetometer(xi, H, hb, dhb)
            if sens:
                for a in range(3):
                    for p in range(n_p):
                        dang[a, p] = (c00 * S[6 + a, p] + c10 * Sd[6 + a, p]
                                      + c01 * S1[6 + a, p] + c11 * Sd1[6 + a, p])
            for c in range(3):
                y = offset[c] + A[c, 0] * hb[0] + A[c, 1] * hb[1] + A[c, 2] * hb[2]
                if mode == 0:
                    m_out[im, c] = y
                elif math.isfinite(y_mag[im, c]):
                    lt, g, gs = sample_loglik(y_mag[im, c], y, w_mag[c], nu, lconst)
                    ll += lt
                    dsig[1 + c] += gs
                if sens and (mode == 0 or math.isfinite(y_mag[im, c])):
                    # row c of A . dhb . dang
                    e0 = A[c, 0] * dhb[0, 0] + A[c, 1] * dhb[1, 0] + A[c, 2] * dhb[2, 0]
                    e1 = A[c, 0] * dhb[0, 1] + A[c, 1] * dhb[1, 1] + A[c, 2] * dhb[2, 1]
                    e2 = A[c, 0] * dhb[0, 2] + A[c, 1] * dhb[1, 2] + A[c, 2] * dhb[2, 2]
                    if mode == 0:
                        for p in range(n_p):
                            dm_out[im, c, p] = e0 * dang[0, p] + e1 * dang[1, p] + e2 * dang[2, p]
                    else:
                        for p in range(n_p):
                            grad[p] += g * (e0 * dang[0, p] + e1 * dang[1, p] + e2 * dang[2, p])
            im += 1
        while js < ns and t_states[js] <= t1:
            th = (t_states[js] - tn) / h
            c00, c10, c01, c11 = hermite(th, h)
            for i in range(N_STATE):
                x_out[js, i] = c00 * x[i] + c10 * F[i] + c01 * x1[i] + c11 * F1[i]
            js += 1
        x, x1 = x1, x
        F, F1 = F1, F
        if sens:
            S, S1 = S1, S
            Sd, Sd1 = Sd1, Sd
        n += 1
    return ll
