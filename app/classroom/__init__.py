"""Classroom mode (``nrotor-lab --classroom``): one server for a lab session, a private flight
per student, the instructor's overview and controls (issue 17).

One job per module: :mod:`.lobby` (the HTTP front door: names, redirects, the token),
:mod:`.sessions` (a student's engine, viser server and unchanged :class:`app.server.Dashboard`;
the pool that keeps, pauses and frees them), :mod:`.remote` (a session in a process of its
own, as the command runs them), :mod:`.gate` (a viser server only its key opens,
with each tab's traffic throttled), :mod:`.capacity` (what the machine holds in real time),
:mod:`.overview` (the instructor's table), :mod:`.instructor` (the instructor's page),
:mod:`.projector` (one student mirrored there) and :mod:`.run` (the command).
"""
