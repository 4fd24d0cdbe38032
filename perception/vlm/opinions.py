"""The VLM's opinions on the candidates of one mission, one per viewpoint.

Why: a real VLM at temperature 0 is *consistently* wrong about a given view: the same crop
asked twice gets the same answer, so votes on one crop buy nothing. What does buy
reliability is a second opinion from somewhere else. So opinions are kept per candidate in an
:class:`OpinionLedger` (a plain object the mission's verify leaves share, like the phase
machine the adaptive pattern's leaves share), each with the viewpoint it was formed from,
and a new question is only asked from a viewpoint no earlier opinion came from (the robot
moved or the box grew or shrank enough). A confirmation and a rejection both need agreeing
opinions from distinct viewpoints; a single wrong "no" never rejects the true target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

from perception.geometry import near_any


@dataclass(frozen=True)
class Viewpoint:
    """Where an opinion was formed: the camera's planar position, the box's shorter side and
    the range to the candidate (``inf`` when its world point is unknown)."""

    x: float
    y: float
    side_px: float
    range_m: float = math.inf


@dataclass(frozen=True)
class Opinion:
    """One usable VLM verdict on a candidate, and the viewpoint it came from."""

    match: bool
    confidence: float
    reason: str
    viewpoint: Viewpoint


def distinct_viewpoints(a: Viewpoint, b: Viewpoint, min_move_fraction: float = 0.35,
                        min_size_ratio: float = 1.3) -> bool:
    """Whether two viewpoints show a candidate differently enough for independent opinions:
    the range changed by ``min_size_ratio``, or the camera moved ``min_move_fraction`` of the
    range (about 20 degrees around the candidate). A step of a few centimetres at several
    metres is the same view to a model.

    The range is compared where both are known; the box's side stands in for it only where
    one is not (the side of a tracked box swells and shrinks as the detector's box jitters or
    the object is cut by the frame's edge, with the robot standing still, and a model asked
    from the same place answers the same)."""
    if math.isfinite(a.range_m) and math.isfinite(b.range_m):
        ratio = max(a.range_m, b.range_m) / max(1e-6, min(a.range_m, b.range_m))
    else:
        ratio = max(a.side_px, b.side_px) / max(1e-6, min(a.side_px, b.side_px))
    moved = math.hypot(a.x - b.x, a.y - b.y)
    return ratio >= min_size_ratio or moved >= min_move_fraction * min(a.range_m, b.range_m)


#: Opinions from distinct viewpoints after which a candidate still undecided is not the target:
#: a model that cannot make up its mind from this many views will not from the next, and a
#: robot that keeps backing off for one more would never finish (it is set aside like a
#: rejected one, and the search goes on).
MAX_OPINIONS = 6

#: A second look at a rejected candidate comes from another side: a camera bearing round the
#: candidate at least this far from the bearing of every opinion it already has. The views
#: along one line of approach share their light and background, and a model wrong about one
#: of them tends to be wrong about the others.
SECOND_LOOK_SIDE_RAD = math.radians(45.0)


def bearing_apart(centre, a, b) -> float:
    """The angle, radians in [0, pi], between the bearings of ``a`` and ``b`` seen from ``centre`` (planar)."""
    da = math.atan2(a[1] - centre[1], a[0] - centre[0])
    db = math.atan2(b[1] - centre[1], b[0] - centre[0])
    return abs((da - db + math.pi) % (2.0 * math.pi) - math.pi)


def from_another_side(point, here, earlier, min_rad: float = SECOND_LOOK_SIDE_RAD) -> bool:
    """Whether the camera at ``here`` sees ``point`` from a bearing at least ``min_rad`` from each
    of the ``earlier`` camera positions' (planar ``(x, y)``; True when there are none)."""
    return all(bearing_apart(point, here, e) >= min_rad for e in earlier)


def decide(yes: int, no: int, votes: int, votes_to_reject: int) -> Optional[bool]:
    """The verdict of the opinions so far: True with ``votes`` yes and more yes than no,
    False with ``votes_to_reject`` no and more no than yes, or with :data:`MAX_OPINIONS`
    opinions and still neither; None while undecided."""
    if yes >= votes and yes > no:
        return True
    if no >= votes_to_reject and no > yes:
        return False
    if yes + no >= MAX_OPINIONS:
        return False
    return None


@dataclass
class _Candidate:
    track_ids: set
    world_point: Optional[tuple[float, float, float]]
    opinions: list = field(default_factory=list)
    #: For a candidate looked at again after its rejection (:meth:`OpinionLedger.reopen_rejected`):
    #: the "no" opinions that now reject it (one more than it had).
    reject_at: Optional[int] = None
    #: Set aside undecided after the looks a pattern allows it (:meth:`OpinionLedger.set_aside`).
    set_aside: bool = False
    #: A verdict on it came out "not the target" (:meth:`OpinionLedger.verdict`).
    rejected: bool = False
    #: Reopened, and to be taken up again only from another side (:data:`SECOND_LOOK_SIDE_RAD`)
    #: until its first opinion since: the opinions it had when reopened.
    side_pending: Optional[int] = None


class OpinionLedger:
    """The VLM's opinions on each candidate of one mission, by track id and by place.

    Args:
        radius_m: a candidate within this of an earlier one (planar) is the same one.
        min_move_fraction: see :func:`distinct_viewpoints`.
        min_size_ratio: see :func:`distinct_viewpoints`.
    """

    def __init__(self, radius_m: float = 0.5, min_move_fraction: float = 0.35, min_size_ratio: float = 1.3) -> None:
        self.radius_m = radius_m
        self.min_move_fraction = min_move_fraction
        self.min_size_ratio = min_size_ratio
        self._candidates: list[_Candidate] = []

    def new_run(self) -> None:
        """Forgets the opinions on every candidate not rejected or set aside: a new run of the
        pattern judges the others afresh.

        The rejected and the set aside keep theirs, as they stay rejected through
        ``/rejected_points``: so that the run's second look (:meth:`reopen_rejected`, once it
        has searched everywhere) covers them as it covers its own. Otherwise a candidate
        rejected in a memory-first mission's local search (two wrong "no"s, from the views on
        the way in) would never be looked at again, where a blind search looks at it twice.
        """
        self._candidates = [c for c in self._candidates if c.rejected or c.set_aside]

    def _find(self, track_id: Optional[int], world_point) -> Optional[_Candidate]:
        for candidate in self._candidates:
            if track_id is not None and track_id in candidate.track_ids:
                return candidate
        for candidate in self._candidates:
            if candidate.world_point is not None and near_any(world_point, [candidate.world_point], self.radius_m):
                if track_id is not None:
                    candidate.track_ids.add(track_id)
                return candidate
        return None

    def _find_or_add(self, track_id: Optional[int], world_point) -> _Candidate:
        candidate = self._find(track_id, world_point)
        if candidate is None:
            candidate = _Candidate(set() if track_id is None else {track_id}, world_point)
            self._candidates.append(candidate)
        return candidate

    def opinions(self, track_id: Optional[int], world_point) -> list[Opinion]:
        """The opinions on the candidate with this track id or near this world point."""
        candidate = self._find(track_id, world_point)
        return list(candidate.opinions) if candidate is not None else []

    def add(self, track_id: Optional[int], world_point, opinion: Opinion) -> None:
        """Records an opinion on the candidate (created on first sight)."""
        candidate = self._find_or_add(track_id, world_point)
        if candidate.world_point is None:
            candidate.world_point = world_point
        candidate.opinions.append(opinion)

    def verdict(self, track_id: Optional[int], world_point, votes: int, votes_to_reject: int) -> Optional[bool]:
        """:func:`decide` on the candidate's opinions (None: undecided, or no such candidate); a
        candidate looked at again after its rejection is rejected by its ``reject_at`` "no"s."""
        candidate = self._find(track_id, world_point)
        if candidate is None:
            return None
        if candidate.set_aside:
            return False
        yes, no = self.tally(candidate.opinions)
        verdict = decide(yes, no, votes, self._reject_votes(candidate, votes_to_reject))
        candidate.rejected = verdict is False
        return verdict

    def set_aside(self, track_id: Optional[int], world_point) -> None:
        """Sets the candidate aside undecided: the pattern looked at it as many times as it
        allows (from places that gave no new viewpoint, say: backing off into a wall), and
        looking again would only park the robot beside it. It is not the target (:meth:`verdict`
        False), not gone back to (:meth:`unfinished`), and its place
        is one :meth:`set_aside_points` lists (created here if it had no opinion yet), until
        :meth:`reopen_rejected` gives it its one second look."""
        self._find_or_add(track_id, world_point).set_aside = True

    def set_aside_points(self) -> list[tuple[float, float, float]]:
        """World points of the candidates :meth:`set_aside` set aside."""
        return [tuple(c.world_point) for c in self._candidates if c.set_aside and c.world_point is not None]

    @staticmethod
    def _reject_votes(candidate: _Candidate, votes_to_reject: int) -> int:
        return votes_to_reject if candidate.reject_at is None else max(votes_to_reject, candidate.reject_at)

    def reopen_rejected(self, votes_to_reject: int) -> list[tuple[float, float, float]]:
        """Gives each candidate rejected by its "no"s one more look; returns their world points.

        Why: the search has looked everywhere once and found nothing better, and a rejection
        may be a model's consistent mistake about a few views (a red ball called orange from
        afar). Its opinions are kept: it is rejected by one more "no" and confirmed only by more
        "yes" than "no" (with two "no"s, three "yes" from distinct viewpoints, none between), so a
        look-alike is no likelier to pass than before. A candidate with more "no"s than it took
        to reject it, set aside undecided by :data:`MAX_OPINIONS` or already looked at again is
        not reopened. One :meth:`set_aside` after too few views is reopened the same way (a
        second look from another side, where the first was blocked): its rules are its own
        "no"s plus one to reject, more "yes" than "no" to confirm.

        A reopened candidate is taken up again only from another side
        (:meth:`second_looks` with ``camera_xy``) until its first opinion since, or until
        :meth:`any_side` lifts that.
        """
        return self._reopen(self._candidates, votes_to_reject)

    def reopen_near(self, point, radius_m: float, votes_to_reject: int) -> list[tuple[float, float, float]]:
        """:meth:`reopen_rejected` for the candidates within ``radius_m`` of ``point`` only (planar).

        Why: where memory recalled the object, a rejection from the views on the way in goes
        against what was verified there before; the second look at it is worth taking first,
        not after the whole search.
        """
        near = [c for c in self._candidates if c.world_point is not None and near_any(c.world_point, [point], radius_m)]
        return self._reopen(near, votes_to_reject)

    def _reopen(self, candidates: list[_Candidate], votes_to_reject: int) -> list[tuple[float, float, float]]:
        reopened = []
        for candidate in candidates:
            yes, no = self.tally(candidate.opinions)
            if candidate.reject_at is not None or candidate.world_point is None:
                continue
            rejected = no == votes_to_reject and no > yes  # by just enough "no"s, not more
            if (rejected or candidate.set_aside) and yes + no < MAX_OPINIONS:
                candidate.reject_at = max(no + 1, votes_to_reject)
                candidate.set_aside = False
                candidate.side_pending = len(candidate.opinions) if candidate.opinions else None
                reopened.append(tuple(candidate.world_point))
        return reopened

    def earlier_views(self, world_point) -> list[tuple[float, float]]:
        """The camera positions ``(x, y)`` the candidate near ``world_point`` was judged from."""
        candidate = self._find(None, world_point)
        return [] if candidate is None else [(o.viewpoint.x, o.viewpoint.y) for o in candidate.opinions]

    def any_side(self, world_point) -> None:
        """Lets the reopened candidate near ``world_point`` be taken up from any side (no view
        from another side can be reached)."""
        candidate = self._find(None, world_point)
        if candidate is not None:
            candidate.side_pending = None

    def _waiting_for_a_side(self, candidate: _Candidate, camera_xy) -> bool:
        if camera_xy is None or candidate.side_pending is None:
            return False
        if len(candidate.opinions) > candidate.side_pending:
            candidate.side_pending = None  # judged from somewhere since: the look is under way
            return False
        earlier = [(o.viewpoint.x, o.viewpoint.y) for o in candidate.opinions]
        return not from_another_side(candidate.world_point, camera_xy, earlier)

    def second_looks(self, camera_xy=None) -> list[tuple[float, float, float]]:
        """World points of candidates looked at again after a rejection and not rejected again
        (the places :func:`behaviours.keys.read_judged_places` no longer holds against them).

        Args:
            camera_xy: where the camera is (planar); with it, a reopened candidate not judged
                since is left out while the camera sees it from a side it was judged from.
        """
        out = []
        for candidate in self._candidates:
            if candidate.reject_at is None or candidate.set_aside:
                continue
            if self._waiting_for_a_side(candidate, camera_xy):
                continue
            yes, no = self.tally(candidate.opinions)
            if no < candidate.reject_at and yes + no < MAX_OPINIONS:
                out.append(tuple(candidate.world_point))
        return out

    def unfinished(self, votes: int, votes_to_reject: int) -> list[tuple[tuple[float, float, float], int, int]]:
        """Candidates the opinions have not decided yet that lean "yes" (at least as many yes as
        no, one opinion at least), with a world point: ``(world_point, yes, no)``, first seen first.
        Where to go back to when the robot lost sight of one before its verdict."""
        out = []
        for candidate in self._candidates:
            yes, no = self.tally(candidate.opinions)
            if candidate.world_point is None or yes + no == 0 or yes < no or candidate.set_aside:
                continue
            if decide(yes, no, votes, self._reject_votes(candidate, votes_to_reject)) is None:
                out.append((tuple(candidate.world_point), yes, no))
        return out

    def is_new(self, opinions: list[Opinion], here: Viewpoint) -> bool:
        """Whether ``here`` is distinct from every viewpoint the opinions came from."""
        return all(distinct_viewpoints(here, o.viewpoint, self.min_move_fraction, self.min_size_ratio)
                   for o in opinions)

    @staticmethod
    def tally(opinions: list[Opinion]) -> tuple[int, int]:
        """``(yes, no)`` counts."""
        yes = sum(o.match for o in opinions)
        return yes, len(opinions) - yes
