"""Stage 6b, second half — labels counted from the landmark over the stripe pieces.

The runs and pieces come from :func:`bctscan.recon._runs.find_runs`. Consecutive runs on a row
whose spacing is a clean multiple of the local period give *counting evidence*:
``slot(right) - slot(left) = round(spacing / period)`` (2 across the landmark or a hidden
stripe). Slots are propagated piece to piece from the landmark (slot -1 left of it, +1 right
of it, 0 is the landmark itself), strongest evidence first. A piece whose evidence disagrees
with its slot, or a run whose neighbours disagree, is dropped: a hole is better than a wrong
surface. A break on one row therefore never shifts the count: the count lives on the piece,
not on the row.
"""

from __future__ import annotations

import heapq

import numpy as np

from bctscan.recon._runs import Runs

#: Slot value of a run that has no trustworthy label.
NO_SLOT = np.iinfo(np.int32).min


def _relations(
    runs: Runs, consistency: float, min_support: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Counting relations between pieces: arrays (a, b, delta, rows).

    Each means ``slot(b) - slot(a) = delta``, seen on ``rows`` rows.
    """
    npc = runs.n_pieces
    piece = runs.piece
    same = runs.same_row_next
    # Every row where two pieces are neighbours, with or without clean evidence.
    i = np.nonzero(same)[0]
    pa, pb = piece[i], piece[i + 1]
    ok = (pa >= 0) & (pb >= 0) & (pa != pb)
    i, pa, pb = i[ok], pa[ok], pb[ok]
    dl = runs.gap_delta[i].astype(np.int64)
    pair = pa.astype(np.int64) * npc + pb
    # Rows that speak against a relation: counted evidence, or a spacing that is not a whole
    # number of periods. Rows whose spacing is fine but whose neighbourhood was too irregular
    # to count on are neutral.
    sdl = runs.spacing_delta[i] if runs.spacing_delta is not None else runs.gap_delta[i]
    speaks = (dl > 0) | (sdl == 0)
    upair, pair_total = np.unique(pair[speaks], return_counts=True)
    key = pair * 8 + dl
    ukey, cnt = np.unique(key, return_counts=True)
    # A relation counts only if it is what these two pieces show on (nearly) every row they
    # are neighbours: across a depth jump the spacing wanders and the relation is refused.
    pos = np.clip(np.searchsorted(upair, ukey // 8), 0, max(upair.size - 1, 0))
    tot = np.where(
        upair.size and (upair[pos] == ukey // 8), pair_total[pos] if upair.size else 0, 0
    )
    use = ((ukey % 8) > 0) & (cnt >= min_support) & (cnt >= consistency * tot)
    ukey, cnt = ukey[use], cnt[use]
    ra = (ukey // 8) // npc
    rb = (ukey // 8) % npc
    rd = ukey % 8
    return ra, rb, rd, cnt


def label_runs(
    runs: Runs, anchors: np.ndarray, *, consistency: float = 0.9, min_support: int = 2
) -> np.ndarray:
    """Slot of every run, counted from the landmark through the stripe pieces.

    Parameters
    ----------
    runs : Runs
    anchors : (A,) int ndarray
        Indices of runs immediately LEFT of a landmark gap (the run after each is right of it).
    consistency : float
        Share of a piece's counting evidence its slot must agree with; also the share of the
        rows where two pieces are neighbours that must show the same slot difference.
    min_support : int
        Rows of evidence needed for a relation between two pieces.

    Returns
    -------
    (R,) int32 ndarray
        Slot per run (negative left of the landmark, positive right; never 0), or
        :data:`NO_SLOT`.
    """
    R = len(runs)
    slots = np.full(R, NO_SLOT, np.int32)
    npc = runs.n_pieces
    if R == 0 or npc == 0 or anchors.size == 0:
        return slots
    piece = runs.piece
    same = runs.same_row_next
    ra, rb, rd, cnt = _relations(runs, consistency, min_support)
    # Adjacency lists.
    adj: list[list[tuple[int, int, int]]] = [[] for _ in range(npc)]
    for x, y, dd, c in zip(ra.tolist(), rb.tolist(), rd.tolist(), cnt.tolist()):
        adj[x].append((y, dd, c))
        adj[y].append((x, -dd, c))
    # Anchor votes.
    anc = anchors[(anchors + 1 < R)]
    anc = anc[same[anc]]
    votes: dict[tuple[int, int], int] = {}
    for p, s in ((piece[anc], -1), (piece[anc + 1], 1)):
        for q in p[p >= 0].tolist():
            votes[(q, s)] = votes.get((q, s), 0) + 1
    bad = np.zeros(npc, bool)

    def propagate() -> np.ndarray:
        slot = np.full(npc, NO_SLOT, np.int64)
        heap: list[tuple[int, int, int]] = []
        per_piece: dict[int, dict[int, int]] = {}
        for (q, s), c in votes.items():
            per_piece.setdefault(q, {})[s] = per_piece.get(q, {}).get(s, 0) + c
        for q, d in per_piece.items():
            if bad[q]:
                continue
            s, c = max(d.items(), key=lambda kv: kv[1])
            if c >= consistency * sum(d.values()):
                heapq.heappush(heap, (-c * 4, q, s))
        while heap:
            negc, q, s = heapq.heappop(heap)
            if slot[q] != NO_SLOT or bad[q]:
                continue
            slot[q] = s
            for y, dd, c in adj[q]:
                if slot[y] == NO_SLOT and not bad[y]:
                    heapq.heappush(heap, (-c, y, s + dd))
        return slot

    for _ in range(3):
        slot = propagate()
        # Consistency per piece.
        sa, sb = slot[ra], slot[rb]
        both = (sa != NO_SLOT) & (sb != NO_SLOT)
        agree = both & (sb - sa == rd)
        good_w = np.zeros(npc)
        bad_w = np.zeros(npc)
        np.add.at(good_w, ra[agree], cnt[agree])
        np.add.at(good_w, rb[agree], cnt[agree])
        dis = both & ~agree
        np.add.at(bad_w, ra[dis], cnt[dis])
        np.add.at(bad_w, rb[dis], cnt[dis])
        new_bad = (bad_w > (1 - consistency) * (good_w + bad_w)) & ~bad
        new_bad |= (slot == 0) & ~bad
        if not new_bad.any():
            break
        bad |= new_bad
    slot[bad] = NO_SLOT
    has = piece >= 0
    slots[has] = slot[piece[has]].astype(np.int32)
    # Per-run check: neighbours on the row must agree with the evidence and keep the order.
    for _ in range(2):
        lab = slots != NO_SLOT
        j = np.nonzero(same & lab & np.roll(lab, -1))[0]
        dj = slots[j + 1].astype(np.int64) - slots[j]
        wrong = dj <= 0
        ev = runs.gap_delta[j] > 0
        wrong |= ev & (dj != runs.gap_delta[j])
        # spacing far from the slot difference even without clean evidence
        sp = (runs.centre[j + 1] - runs.centre[j]) / runs.period[j]
        across_landmark = (slots[j] == -1) & (slots[j + 1] == 1)  # as wide as the slide makes it
        wrong |= (np.abs(sp - dj) > 0.5 + 0.25 * dj) & ~across_landmark
        if not wrong.any():
            break
        slots[j[wrong]] = NO_SLOT
        slots[j[wrong] + 1] = NO_SLOT
    return slots


def inherit_slots(
    strict: Runs,
    strict_slots: np.ndarray,
    grown: Runs,
    *,
    consistency: float = 0.9,
    min_votes: int = 3,
) -> np.ndarray:
    """Labels for the runs of a grown stripe mask, taken from a labelled stricter one.

    The strict mask (modulation above the threshold) is labelled by counting from the
    landmark (:func:`label_runs`); the grown mask (hysteresis near boundaries, where the Gabor
    modulation fades) has the same stripes, longer, plus a few the strict one lost. Counting
    again on the grown mask would let a doubtful run at a boundary break the count of whole
    stripes; instead every grown run whose centre lies in a labelled strict run of the same row
    takes its slot, and a grown stripe piece (rows linked along the stripe) whose inherited
    slots agree (``consistency`` share, at least ``min_votes``) passes its slot to its
    remaining runs: a stripe is extended along itself into the grown area, never across.

    Parameters
    ----------
    strict : Runs
        The strict area's runs.
    strict_slots : (R,) int ndarray
        Their labels (:func:`label_runs`).
    grown : Runs
        The grown area's runs.
    consistency : float
        Share of a grown piece's inherited slots that must agree.
    min_votes : int
        Inherited slots a grown piece needs before it passes its slot on.

    Returns
    -------
    (R_grown,) int32 ndarray
        Each grown run's slot, :data:`NO_SLOT` where not labelled.
    """
    G = len(grown)
    out = np.full(G, NO_SLOT, np.int32)
    lab = strict_slots != NO_SLOT
    if G == 0 or not lab.any():
        return out
    w = int(max(strict.shape[1], grown.shape[1])) + 1
    ks = strict.row[lab].astype(np.int64) * w + strict.start[lab]
    ke = strict.row[lab].astype(np.int64) * w + strict.end[lab]
    ss = strict_slots[lab]
    centre2 = grown.start.astype(np.int64) + grown.end.astype(np.int64)  # twice the centre
    kg = grown.row.astype(np.int64) * w
    j = np.searchsorted(ks, kg + centre2 // 2, side="right") - 1
    jc = np.clip(j, 0, ks.size - 1)
    hit = (j >= 0) & (ks[jc] // w == grown.row) & (2 * (ke[jc] - kg) > centre2)
    out[hit] = ss[jc[hit]]
    piece = grown.piece
    has = hit & (piece >= 0)
    if not has.any():
        return out
    # per piece: the most frequent inherited slot and its share
    pk = piece[has].astype(np.int64)
    sk = out[has].astype(np.int64)
    off = int(sk.min())
    comb = pk * (int(sk.max()) - off + 1) + (sk - off)
    u, c = np.unique(comb, return_counts=True)
    up, us = u // (int(sk.max()) - off + 1), u % (int(sk.max()) - off + 1) + off
    total = np.bincount(pk, minlength=grown.n_pieces)
    order = np.lexsort((-c, up))
    up, us, c = up[order], us[order], c[order]
    first = np.r_[True, up[1:] != up[:-1]]
    bp, bs, bc = up[first], us[first], c[first]
    good = (bc >= min_votes) & (bc >= consistency * total[bp])
    pslot = np.full(grown.n_pieces, NO_SLOT, np.int64)
    pslot[bp[good]] = bs[good]
    fill = (out == NO_SLOT) & (piece >= 0)
    out[fill] = pslot[piece[fill]]
    # a run that inherited against its piece's verdict is dropped (the piece merged two stripes)
    clash = (
        hit
        & (piece >= 0)
        & (pslot[np.maximum(piece, 0)] != NO_SLOT)
        & (pslot[np.maximum(piece, 0)] != out)
    )
    out[clash] = NO_SLOT
    return out
