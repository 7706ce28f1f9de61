"""The human-in-the-loop web app: a person teaches a robot in a browser.

``dempref serve`` runs :func:`dempref.app.server.create_app` under uvicorn.
The layers, edge to core: ``server`` (HTTP routes, validation, auth),
``sessions`` and ``study`` (session logic between the store and the
:class:`~dempref.learner.Learner`), ``store`` (SQLite), ``media`` (animations),
``explain`` (plain-words differences between options).
"""
