"""The 3-D motion viewer built on three.js: a page that plays motion files in an orbiting view.

:mod:`~affectmotion.apps.viewer.assets` turns files into the page's data and writes a static
copy (the demo's page); :mod:`~affectmotion.apps.viewer.server` serves it (``affectmotion
view``). three.js itself is vendored, unmodified, under ``static/vendor/three``.
"""
