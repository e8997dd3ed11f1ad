"""Tolerances and fixed step sizes of the automaton, each with the reason for its value.

Relative quantities are scaled as written next to them (``max(1, b)`` for
squared speeds, ``max(1, L)`` for abscissae, ``1 + |value|`` for margins).
"""

from __future__ import annotations

import numpy as np

# Relative tolerance on the squared speed for "on the curve" decisions.
B_TOL = 1e-9
# One-sided probe offset (relative, in b) just above / below a curve: above the
# engine's 1e-9 inclusion tolerance so the probe really is on one side.
SIDE = 1e-8
# Second, deeper probe (relative, in b) of a sliding mode's inner side.
DEEP = 1e-6
# Look-ahead (relative to max(1, L), m) of the best-stance probe past an event:
# beyond the 1e-9 bands of the engine and of Extremal._arm, short of any real feature.
PROBE = 1e-8
# Commitment (relative to max(1, L), m) of a mode chosen at a root of a sliding
# mode's margins: the curve's own events are armed this far past the start.
COMMIT = 1e-6
# Defect control of the RK45 runs (automaton.integration.solve): at most this many
# runs per integration, probing each step at these fractions of its length.
DEFECT_RUNS = 200
DEFECT_AT = np.array([0.25, 0.5, 0.75])
# Steps longer than this (relative to max(1, L), m) are tested for the defect: the
# rounding of xi, as the output's shortest interval (integration.h_acc). At 1e-6 a
# DB of 5.6e-8 m across a stiff band next to its own curve went untested, its end
# 4e-8 m^2/s^2 off in b: a chord 0.36 m/s^2 outside the stance (terrain_s15_139,
# 13 N). The test's difference stays inside the step (kernels.DEFECT_FD).
DEFECT_FLOOR = 1e-9
# An RK45 run of more steps than this is retried with LSODA (stiff stretches).
STIFF_STEPS = 400
# Two stance curves within this (relative) of each other achieve the MVC together.
TIE = 1e-12
# Step of the central finite difference of a curve beta(xi) (m).
FD_STEP = 1e-6
# One-sided slopes of a stance curve that differ by more than this (relative) mark a
# kink (a smooth curve's differ by ~FD_STEP |beta''|, 1e-4 at a curvature of 100).
KINK = 1e-3
# Margin tolerance (m/s^2, scaled by 1 + |value|) for followability tests.
M_TOL = 1e-7
# DB starts this far (relative, in b) below a critical point: steps off the
# tangency between the DB curve and the MVC there, whose second-order contact
# rounding and finite-difference slopes cannot resolve (changes T by ~1e-7).
CP_OFFSET = 1e-6
# A sliding mode starts on its curve where the profile reached it: a start farther
# off the profile's b than this (relative, in b; events are located to ~1e-12) is a
# jump of the profile at one point, never a verdict (terrain_s21_088 on lp-warm: a
# b_min read across a polygon's sliver edge, a slide from b = 0 at b = 3.57).
SLIDE_START = 1e-6
# Backstop only: termination rests on the revisit rule (see Automaton.enter);
# a plan of the built-ins or the fuzz corpus makes well under 100 transitions.
MAX_TRANSITIONS = 5000
# Two entries of one state closer than this (relative to max(1, L)) in xi, and
# 1e-9 (relative) in b, are the same point: a revisit, i.e. a cycle.
SAME_XI = 1e-12
