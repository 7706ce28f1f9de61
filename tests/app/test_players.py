"""The media service's order of work: what a page shows now is rendered first."""

from dempref.app.players import Players, _Render, media_owner
from dempref.domains.rendering import BACKGROUND, FOREGROUND, RenderTicket

CONFIG = {"domain": "tosser", "query_seed": 0}


def rendering(players, session_id, key, priority=FOREGROUND):
    """A render of ``key`` in progress, as :meth:`Players._strip` registers it."""
    render = _Render(RenderTicket(priority))
    players._renders[(media_owner(session_id, CONFIG, key), key)] = render
    return render.ticket


def test_leaving_the_gallery_for_a_question_serves_the_question_first():
    players = Players(None, None, prerender=False)
    players.show("a", CONFIG, ["t1", "t2", "t3"])  # the gallery
    gallery = [rendering(players, "a", key) for key in ("t1", "t2", "t3")]
    players.show("a", CONFIG, ["t3", "t7"])  # the first question: t3 and t7
    assert [ticket.priority for ticket in gallery] == [BACKGROUND, BACKGROUND, FOREGROUND]


def test_a_trajectory_another_page_still_shows_keeps_its_priority():
    players = Players(None, None, prerender=False)
    players.show("a", CONFIG, ["t1", "t2"])
    players.show("b", CONFIG, ["t2"])  # another person's page shows t2 (media are shared)
    t1, t2 = rendering(players, "a", "t1"), rendering(players, "a", "t2")
    players.show("a", CONFIG, ["t9"])
    assert (t1.priority, t2.priority) == (BACKGROUND, FOREGROUND)
    players.show("b", CONFIG, ["t9"])  # now nobody shows t2
    assert t2.priority == BACKGROUND
