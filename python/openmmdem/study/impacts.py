"""Single-impact benchmarks of the Hertz-Mindlin model after Chung & Ooi (2011, "Benchmark tests for
verifying discrete element modelling codes at particle impact level"), and an independent solution of
the same single-contact equations (scipy's solve_ivp) for the oblique impact.

Used by the validation tests and by examples/contact_models.py (tables and figure).  All SI."""
import math
import warnings

import numpy as np
from scipy.integrate import solve_ivp

import openmmdem as dem
from openmmdem import contact

# aluminium-like spheres: E, nu, rho, R (SI)
E, NU, RHO, R = 7.0e10, 0.33, 2700.0, 0.1
SQRT56 = math.sqrt(5.0 / 6.0)


def floor(size=1.0):
    """A flat square floor in the plane y = 0 (two triangles, normal +y).

    Parameters
    ----------
    size : float, optional
        Side of the square (m), centred on the origin.

    Returns
    -------
    trimesh.Trimesh
        The floor (m).
    """
    import trimesh

    s = size / 2
    v = np.array([[-s, 0, -s], [s, 0, -s], [s, 0, s], [-s, 0, s]], float)
    return trimesh.Trimesh(vertices=v, faces=np.array([[0, 3, 2], [0, 2, 1]]), process=False)


def two_sphere_impact(speed, steps_per_contact, restitution=1.0):
    """Two identical spheres (the module's E, nu, rho, R) meeting head on.

    Parameters
    ----------
    speed : float
        Relative approach speed (m/s).
    steps_per_contact : int
        Time steps per theoretical contact duration.
    restitution : float, optional
        Coefficient of restitution (dimensionless).

    Returns
    -------
    duration : float
        The contact's duration (s), from the overlap's zero crossings interpolated within a step.
    max_overlap : float
        Largest overlap (m).
    max_force : float
        Largest normal force (N).
    theory : tuple of float
        :func:`hertz_theory`'s (duration s, max overlap m, max force N).
    """
    mat = dem.Material(density=RHO, restitution=restitution, friction=0.0, youngs_modulus=E, poisson_ratio=NU)
    scene = dem.Scene(contact_model="hertz_mindlin", gravity=(0, 0, 0))
    gap = 1e-6
    scene.add_particles([[-R - gap / 2, 0, 0], [R + gap / 2, 0, 0]], R, mat,
                        velocities=[[speed / 2, 0, 0], [-speed / 2, 0, 0]])
    m = contact.sphere_mass(R, RHO)
    theory = hertz_theory(m / 2, R / 2, contact.effective_youngs_modulus(E, NU, E, NU), speed)
    dt = theory[0] / steps_per_contact
    sim = scene.simulation(timestep=dt, impact_speed=speed)
    overlaps, forces = [], []
    n = int((gap / speed + 1.3 * theory[0]) / dt) + 2
    for _ in range(n):
        sim.step(1)
        x = sim.positions
        overlaps.append(2 * R - (x[1, 0] - x[0, 0]))
        forces.append(abs(sim.forces[0, 0]) if overlaps[-1] > 0 else 0.0)
    d = np.array(overlaps)
    inside = np.flatnonzero(d > 0)
    a, b = inside[0], inside[-1]
    start = (a - 1) + (-d[a - 1]) / (d[a] - d[a - 1])     # zero crossings, in steps
    end = b + d[b] / (d[b] - d[b + 1])
    return (end - start) * dt, float(d.max()), float(max(forces)), theory


def hertz_theory(mstar, rstar, estar, speed):
    """Duration, largest overlap and largest force of an elastic Hertz impact.

    Parameters
    ----------
    mstar : float
        Effective mass (kg).
    rstar : float
        Effective radius (m).
    estar : float
        Effective Young's modulus (Pa).
    speed : float
        Normal impact speed (m/s).

    Returns
    -------
    tuple of float
        (duration s, max overlap m, max force N).
    """
    return (contact.hertz_contact_time(mstar, rstar, estar, speed), contact.hertz_max_overlap(mstar, rstar, estar, speed),
            contact.hertz_max_force(mstar, rstar, estar, speed))


def sphere_plane_contact_time(speed):
    """Hertz contact duration of the module's sphere against a wall of its own material.

    Parameters
    ----------
    speed : float
        Normal impact speed (m/s).

    Returns
    -------
    float
        The contact time (s).
    """
    m = contact.sphere_mass(R, RHO)
    return contact.hertz_contact_time(m, R, contact.effective_youngs_modulus(E, NU, E, NU), speed)


def sphere_plane_impact(speed, angle_deg, restitution, friction, steps_per_contact=400, platform="Reference"):
    """A sphere (the module's E, nu, rho, R) hitting the floor, with Hertz-Mindlin contacts.

    Parameters
    ----------
    speed : float
        Impact speed (m/s).
    angle_deg : float
        Angle of incidence from the normal (degrees).
    restitution : float
        Coefficient of restitution (dimensionless).
    friction : float
        Coulomb friction coefficient (dimensionless).
    steps_per_contact : int, optional
        Time steps per theoretical contact duration.
    platform : {"Reference", "CPU"}, optional
        The OpenMM platform.

    Returns
    -------
    v_n : float
        Rebound normal velocity (m/s, +y up).
    v_t : float
        Rebound tangential velocity (m/s).
    spin : float
        Spin about z (rad/s).
    dissipated : dict
        The plugin's dissipated energy by mechanism (J).
    kinetic_lost : float
        Kinetic energy lost, translational and rotational (J).
    """
    mat = dem.Material(density=RHO, restitution=restitution, friction=friction, youngs_modulus=E, poisson_ratio=NU)
    scene = dem.Scene(contact_model="hertz_mindlin", gravity=(0, 0, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")    # an open mesh
        scene.add_mesh(floor(), mat)
    th = math.radians(angle_deg)
    v0 = np.array([speed * math.sin(th), -speed * math.cos(th), 0.0])
    scene.add_particles([[0.0, R, 0.0]], R, mat, velocities=[v0])
    tc = sphere_plane_contact_time(speed * math.cos(th))
    dt = tc / steps_per_contact
    sim = scene.simulation(timestep=dt, platform=platform, impact_speed=speed)
    m = sim.masses[0]
    inertia = 0.4 * m * R**2
    sim.step(int(1.6 * steps_per_contact))
    v, w = sim.velocities[0], sim.angular_velocities[0]
    kinetic_lost = 0.5 * m * speed**2 - (0.5 * m * float(v @ v) + 0.5 * inertia * float(w @ w))
    return v[1], v[0], w[2], sim.contact_statistics["dissipated_energy"], kinetic_lost


def oblique_ode(speed, angle_deg, restitution, friction, cap="compressive"):
    """The Hertz-Mindlin sphere-plane contact as continuous equations, integrated independently.

    solve_ivp (Radau, rtol 1e-10) with stick and slip as phases switched by events.  State: overlap d,
    its rate u (positive approaching), tangential velocity vt, spin w, and in the sticking phase the
    tangential spring xi.  The contact point moves at vs = vt + a w, a = R - d (the contact point lies
    in the overlap's plane).

    Parameters
    ----------
    speed : float
        Impact speed (m/s).
    angle_deg : float
        Angle of incidence from the normal (degrees).
    restitution : float
        Coefficient of restitution (dimensionless).
    friction : float
        Coulomb friction coefficient (dimensionless).
    cap : {"compressive", "absolute"}, optional
        The friction limit: mu max(F_n, 0) (this engine) or mu |F_n| (LIGGGHTS).

    Returns
    -------
    v_t : float
        Rebound tangential velocity (m/s).
    spin : float
        Spin about z (rad/s).
    impulse_ratio : float
        Friction impulse / (mu * normal impulse) (dimensionless).
    """
    m = contact.sphere_mass(R, RHO)
    inertia = 0.4 * m * R**2
    es = contact.effective_youngs_modulus(E, NU, E, NU)
    gs = contact.effective_shear_modulus(E, NU, E, NU)
    zeta = -contact.beta(restitution)

    def normal(d, u):
        sn = 2 * es * math.sqrt(R * max(d, 0.0))
        eta = 2 * SQRT56 * zeta * math.sqrt(sn * m)
        fn = 4.0 / 3.0 * es * math.sqrt(R) * max(d, 0.0) ** 1.5 + eta * u
        return fn, sn, eta

    def limit(fn):
        return friction * (max(fn, 0.0) if cap == "compressive" else abs(fn))

    def tangential_coefficients(d):
        kt = 8 * gs * math.sqrt(R * max(d, 0.0))
        return kt, 2 * SQRT56 * zeta * math.sqrt(kt * m)

    def stick_rhs(t, y):
        d, u, vt, w, xi = y
        fn, _, _ = normal(d, u)
        kt, etat = tangential_coefficients(d)
        vs = vt + (R - d) * w
        ft = -kt * xi - etat * vs
        return [u, -fn / m, ft / m, (R - d) * ft / inertia, vs]

    def slide_rhs(sign):
        def rhs(t, y):
            d, u, vt, w = y
            fn, _, _ = normal(d, u)
            ft = -sign * limit(fn)
            return [u, -fn / m, ft / m, (R - d) * ft / inertia]
        return rhs

    def separated(t, y):
        return y[0] + 1e-12 * R if t > 0 else 1.0
    separated.terminal, separated.direction = True, -1

    def starts_sliding(t, y):
        # A stick phase entered from sliding starts with the force exactly at the limit; solve_ivp finds
        # only strict sign changes after the start, so the limit is raised by a part in 1e9: a stick that
        # cannot hold (the force at once grows past the limit) is then ended at once instead of missed.
        d, u, vt, w, xi = y
        fn, _, _ = normal(d, u)
        kt, etat = tangential_coefficients(d)
        return abs(kt * xi + etat * (vt + (R - d) * w)) - limit(fn) * (1.0 + 1e-9) if d > 1e-9 * R else -1.0
    starts_sliding.terminal, starts_sliding.direction = True, 1

    def sticks_again(sign):
        # Sliding lasts while the spring, held at the limit, would have to stretch faster than the
        # contact point slips: s (vs - dxi/dt) > 0 with xi = (s limit - eta_t vs)/k_t.  Differentiated
        # numerically over a tiny interval of the sliding equations themselves.
        rhs = slide_rhs(sign)

        def xi_of(y):
            d, u, vt, w = y
            fn, _, _ = normal(d, u)
            kt, etat = tangential_coefficients(d)
            vs = vt + (R - d) * w
            return (sign * limit(fn) - etat * vs) / kt, vs

        def event(t, y):
            if y[0] < 1e-6 * R:
                return 1.0
            h = 1e-9 * tc
            dy = np.asarray(rhs(t, y))
            xa, vs = xi_of(np.asarray(y) - h * dy)
            xb, _ = xi_of(np.asarray(y) + h * dy)
            return sign * (vs - (xb - xa) / (2 * h))
        event.terminal, event.direction = True, -1
        return event

    th = math.radians(angle_deg)
    tc = sphere_plane_contact_time(speed * math.cos(th))
    y = [0.0, speed * math.cos(th), speed * math.sin(th), 0.0, 0.0]
    t, phase, sign = 0.0, "stick", 1.0
    impulse_t = impulse_n = 0.0
    scale = np.array([1e-3 * R, speed, speed, speed / R, 1e-3 * R])
    for _ in range(50):
        if phase == "stick":
            sol = solve_ivp(stick_rhs, (t, t + 3 * tc), y, method="Radau", rtol=1e-10, atol=1e-12 * scale,
                            events=[separated, starts_sliding], dense_output=False)
        else:
            sol = solve_ivp(slide_rhs(sign), (t, t + 3 * tc), y[:4], method="Radau", rtol=1e-10,
                            atol=1e-12 * scale[:4], events=[separated, sticks_again(sign)])
        vt_change = sol.y[2, -1] - y[2]
        u_change = sol.y[1, -1] - y[1]
        impulse_t += -m * vt_change
        impulse_n += -m * u_change
        t = sol.t[-1]
        if sol.status == 1 and len(sol.t_events[0]):
            y = list(sol.y[:, -1])
            break
        if sol.status != 1:
            raise RuntimeError("the contact did not end within 3 contact times")
        if phase == "stick":
            d, u, vt, w, xi = sol.y[:, -1]
            kt, etat = tangential_coefficients(d)
            sign = math.copysign(1.0, kt * xi + etat * (vt + (R - d) * w))
            y, phase = [d, u, vt, w], "slide"
        else:
            d, u, vt, w = sol.y[:, -1]
            fn, _, _ = normal(d, u)
            kt, etat = tangential_coefficients(d)
            xi = (sign * limit(fn) - etat * (vt + (R - d) * w)) / kt
            y, phase = [d, u, vt, w, xi], "stick"
    return y[2], y[3], impulse_t / (friction * impulse_n)
