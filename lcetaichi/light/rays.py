"""One vertical ray through one sub-triangle of the deformed strip, and what a path through the
material does to the light there: the geometry of the crossing and the steady Corbett-Warner law
of one segment in closed form (Taichi functions, inlined by LightModel's passes for every
crossing; light/model.py has the model they serve)."""

import taichi as ti


@ti.func
def ray_hits(pa, pb, pc, xr, right: ti.template()):
    """Where the vertical line x = xr crosses triangle (pa, pb, pc).

    Returns (count, y, W): count 0 or 2 crossings (half-open rule on each edge: [lo, hi)
    for right = 1, the right-hand limit; (lo, hi] for right = 0), their heights y (2-vector)
    and the linear interpolation weights W (2 x 3) of the triangle's vertices at them."""
    P = [pa, pb, pc]
    count = 0
    y = ti.Vector([0.0, 0.0])  # the default real: the run's precision
    W = ti.Matrix([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    for e in ti.static(range(3)):
        ia, ib = ti.static(e, (e + 1) % 3)
        xa, xb = P[ia][0], P[ib][0]
        lo, hi = ti.min(xa, xb), ti.max(xa, xb)
        inside = False
        if ti.static(right):
            inside = lo <= xr and xr < hi
        else:
            inside = lo < xr and xr <= hi
        if inside:
            s = (xr - xa) / (xb - xa)
            yy = P[ia][1] + s * (P[ib][1] - P[ia][1])
            if count == 0:
                y[0] = yy
                W[0, ia] = 1.0 - s
                W[0, ib] = s
            else:
                y[1] = yy
                W[1, ia] = 1.0 - s
                W[1, ib] = s
            count += 1
    return count, y, W


@ti.func
def segment_below(y, v, yn):
    """(length, value at the bottom, value at the top) of the part of segment y (2 heights,
    values v) below height yn; values linear along the segment."""
    ylo, yhi, vlo, vhi = y[0], y[1], v[0], v[1]
    if ylo > yhi:
        ylo, yhi, vlo, vhi = y[1], y[0], v[1], v[0]
    length = 0.0
    vtop = vlo
    if yn > ylo:
        top = ti.min(yhi, yn)
        length = top - ylo
        if yhi > ylo:
            vtop = vlo + (vhi - vlo) * (top - ylo) / (yhi - ylo)
    return length, vlo, vtop, ylo


@ti.func
def steady_segment(v, g, ds, eps):
    """log(I/I_s) after a path ds/d (dimensionless) through material of activity g,
    entering with log(I/I_s) = v.

    With u = I/I_s and b = 1 - g the steady law du/ds = -u n_t / d, n_t = 1 - g u/(1 + u),
    separates: F(u) = ln u + g ln(1 + b u)/b (b -> 0: ln u + u) drops by ds.  Solved for
    the new v by Newton's method bracketed between Beer's law and no attenuation, to eps
    relative."""
    b = 1.0 - g
    target = v + _lterm(v, g, b) - ds
    lo = v - ds
    hi = v
    vn = lo
    for _ in range(80):
        eu = ti.exp(vn)
        G = vn + _lterm(vn, g, b) - target
        if G > 0.0:
            hi = vn
        else:
            lo = vn
        dG = 1.0 + g * eu / (1.0 + b * eu)
        step = G / dG
        nxt = vn - step
        if nxt <= lo or nxt >= hi:
            nxt = 0.5 * (lo + hi)
        done = ti.abs(nxt - vn) <= eps * (1.0 + ti.abs(vn))
        vn = nxt
        if done:
            break
    return vn


@ti.func
def _lterm(v, g, b):
    eu = ti.exp(v)
    r = g * eu
    if b > 1e-6:
        r = g * ti.log(1.0 + b * eu) / ti.max(b, 1e-6)
    return r
