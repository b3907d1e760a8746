"""The former name of :mod:`fixtures`, kept so that tests written against it still import
(``from _fixtures_user import run, temp_files``); new tests import from ``fixtures``.
Delete it once no test imports it."""

from fixtures import *  # noqa: F401,F403 - the same objects under the old module name
from fixtures import ROOT, mk2_result  # noqa: F401 - mk2_result is a fixture

REPO = ROOT  # the old module's name for the repository root
