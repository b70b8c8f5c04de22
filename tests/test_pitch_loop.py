"""The linear pitch loop (controllers/pitch_loop.py).

Sources: hand-solved loops (an integrator; the rigid short-period double integrator
with the attitude feedback, whose crossover, phase margin and closed-loop poles have
closed forms), and for the paper's loop an independent formulation: its rigid
approximation ``s^2 + K_Q M s + K_Q K_alpha M = 0`` with ``M`` the elevator's pitch
acceleration per radian read off the trim linearisation.
"""

import math

import control as ct
import numpy as np
import pytest

from ahv_analysis.controllers.pitch_loop import loop_margins, pitch_loop, servo


def test_integrator_loop():
    # L = a / s: crossover a, phase margin 90 deg, delay margin (pi/2) / a
    a = 204.0
    p = loop_margins(ct.ss(ct.tf([a], [1.0, 0.0])))
    assert p.crossover_rad_s == pytest.approx(a, rel=1e-9)
    assert p.phase_margin_deg == pytest.approx(90.0, abs=1e-9)
    assert p.delay_margin_s == pytest.approx(0.5 * math.pi / a, rel=1e-9)
    np.testing.assert_allclose(p.poles, [-a], rtol=1e-12)


def test_rigid_pitch_loop_has_its_closed_forms():
    # L = c (s + k) / s^2: |L(jw)| = 1 at w^2 = (c^2 + sqrt(c^4 + 4 c^2 k^2)) / 2,
    # phase margin atan(w / k), closed loop s^2 + c s + c k = 0
    c, k = 204.0, 1800.0
    p = loop_margins(ct.ss(ct.tf([c, c * k], [1.0, 0.0, 0.0])))
    w = math.sqrt((c * c + math.sqrt(c ** 4 + 4 * c * c * k * k)) / 2.0)
    assert p.crossover_rad_s == pytest.approx(w, rel=1e-9)
    assert p.phase_margin_deg == pytest.approx(math.degrees(math.atan(w / k)), abs=1e-7)
    np.testing.assert_allclose(np.sort_complex(p.poles),
                               np.sort_complex(np.roots([1.0, c, c * k])), rtol=1e-9)
    assert p.stable


def test_the_papers_pitch_loop_against_its_rigid_approximation():
    from ahv_analysis.analysis.linearize import linearize_at_trim
    from ahv_analysis.analysis.trim import find_trim

    ideal = pitch_loop()
    # gains of the bounds at t = 0: k_Q pi / (2 * 14 deg/s), k_alpha pi / (2 * 0.4 deg)
    assert ideal.K_Q == pytest.approx(25 * math.pi / (2 * math.radians(14.0)), rel=1e-12)
    assert ideal.K_alpha == pytest.approx(8 * math.pi / (2 * math.radians(0.4)), rel=1e-12)
    sys = linearize_at_trim(find_trim(6000.0, 80000.0, 0.0, alpha=math.radians(3.5))).sys
    M = abs(float(np.asarray(sys.B)[list(sys.state_labels).index("Q"),
                                     list(sys.input_labels).index("delta_e")]))
    rigid = np.roots([1.0, ideal.K_Q * M, ideal.K_Q * ideal.K_alpha * M])
    fast = ideal.poles[np.argmax(np.abs(ideal.poles))]
    # the flexible modes move the pair by a few per cent
    assert abs(fast) == pytest.approx(abs(rigid[0]), rel=0.05)
    assert ideal.stable
    # regression values (2026-12-24): crossover 624 rad/s, phase margin 19.1 deg,
    # delay margin 0.53 ms: the loop an ideal elevator closes
    assert ideal.crossover_rad_s == pytest.approx(623.8, rel=5e-3)
    assert ideal.phase_margin_deg == pytest.approx(19.1, abs=0.2)
    assert ideal.delay_margin_s == pytest.approx(0.535e-3, rel=1e-2)


def test_a_servo_the_loop_cannot_live_with():
    # The default servo (40 rad/s, 0.7) leaves the pitch loop unstable; one of
    # 3000 rad/s keeps it, barely: the guarantee is one of an instantaneous elevator.
    assert not pitch_loop(actuator="scenario").stable
    assert not pitch_loop(actuator=(1000.0, 0.7)).stable
    fastest = pitch_loop(actuator=(3000.0, 0.7))
    assert fastest.stable and 0.0 < fastest.phase_margin_deg < 5.0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="omega_n = -1.0 must be a finite number > 0"):
        servo(-1.0, 0.7)
    with pytest.raises(ValueError, match="t = -1.0 must be a finite time >= 0"):
        pitch_loop(t=-1.0)


def test_the_aoa_bound_sets_the_servo_the_loop_needs():
    # studies/pitch_loop_servo.py: the smallest stable servo bandwidth barely moves with
    # k_Q (or beta_Q(0)), and falls with the AoA bound beta_alpha(0), whose gain
    # K_alpha = k_alpha pi / (2 beta_alpha) multiplies the attitude feedback.
    from ahv_analysis.controllers.scenario import paper_scenario

    base = paper_scenario()
    servo_1000 = (1000.0, 0.7)
    assert not pitch_loop(base.replace(k_Q=base.k_Q / 4), actuator=servo_1000).stable
    wide = base.replace(beta_alpha_w0_deg=4 * base.beta_alpha_w0_deg)
    assert pitch_loop(wide, actuator=servo_1000).stable
    assert pitch_loop(wide).K_alpha == pytest.approx(pitch_loop(base).K_alpha / 4, rel=1e-12)
