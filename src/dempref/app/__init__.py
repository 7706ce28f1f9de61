"""The human-in-the-loop web app: a person teaches a robot in a browser.

``dempref serve`` runs :func:`dempref.app.server.create_app` under uvicorn.
The layers, edge to core:

- ``server`` (the app, its middleware and error handlers) and ``routes/`` (the
  HTTP routes by area: domains, sessions, media, uploads, study), with
  ``security`` (hosts, origins, headers, rate limits, tokens);
- ``sessions``: :class:`~dempref.app.sessions.SessionManager`, which creates
  sessions and composes the rooms below; ``study``: the user-study mode on top;
- ``config``: a session's learner configuration, and the one place that builds
  its :class:`~dempref.learner.Learner`;
- the rooms: ``replay`` (the session log replayed in memory), ``demonstrations``,
  ``questions`` (query choice, answers, stopping; ``speculation`` and
  ``priority`` work ahead of time), ``results`` (result page, export);
- the shared services: ``resources`` (domains, query sets), ``players`` (the
  media service: every render, ahead of time too; ``media`` encodes, ``plots``
  draws), ``teleop`` (live teleoperation on the server), ``uploads``;
- ``store`` (SQLite), ``facts`` (what a domain declares about itself),
  ``explain`` (plain-words differences between options).
"""
