"""What the benchmark runs: the synthetic scenes of a given number of people through a rig, and
the chain's stages (:data:`STAGES`) as separately callable steps on one frame, so that each
can be timed on its own."""

from __future__ import annotations

#: The stages timed, in chain order.
STAGES = ("evidence", "mmg", "cluster_triangulate", "crg", "initial_pose", "prg", "total")
#: The graph stages whose sum is the paper's "graph" time (MMG + CRG + PRG and what joins them).
GRAPH_STAGES = ("evidence", "mmg", "cluster_triangulate", "crg", "prg")


def scenes_with(rig, people: int, count: int, seed: int, space=None):
    """``count`` synthetic frames of exactly ``people`` people through ``rig`` (a Rig)."""
    from mvgnn.data.synthetic import SceneSampler, SyntheticFrames, capture_space_from_cameras

    center, size = capture_space_from_cameras(rig.cameras) if space is None else space
    sampler = SceneSampler(
        rig.cameras, space_center=center, space_size=size, min_people=people,
        max_people=people, near_probability=0.0, tries_per_person=256,
    )  # fmt: skip
    frames = SyntheticFrames(sampler, num_scenes=count, seed=seed, advance_epochs=False,
                             view_names=list(rig.names))  # fmt: skip
    return list(frames)


class _Stages:
    """The chain's stages as separately callable steps on one frame."""

    def __init__(self, pipeline):
        self.pipeline = pipeline

    def run(self, frame) -> dict:
        """Every stage once, in order: ``{stage: callable}`` closures bound to this frame's
        intermediate results, run by the caller (so each can be timed on its own)."""
        from mvgnn.models.association import cluster_candidates, triangulate_clusters
        from mvgnn.models.descriptors import frame_features

        p, state = self.pipeline, {}

        def evidence():  # built once a frame and read by MMG, CRG and PRG, as in the pipeline
            state["source"] = frame_features(frame)

        def mmg():
            state["graph"] = graph = p.matcher.build_graph(frame, source=state["source"])
            state["pairs"] = p.matcher.pair_scores(graph)

        def cluster_triangulate():
            graph, (pairs, scores) = state["graph"], state["pairs"]
            labels = cluster_candidates(
                pairs, scores, graph.view_index, p.matcher.hparams.threshold
            )
            state["proposals"] = triangulate_clusters(
                graph.pixel, graph.view_index, labels, frame.cameras,
                pair_scores=(pairs, scores), weights=graph.score,
            )  # fmt: skip
            state["centres"] = state["proposals"].centres.to(frame.cameras.dtype).reshape(-1, 3)

        def crg():
            if p.refiner is not None:
                refined = p.refiner.refine(frame, state["proposals"], source=state["source"])
                state["centres"] = refined.centres.to(frame.cameras.dtype).reshape(-1, 3)
                state["queries"] = int(refined.queries)

        def initial_pose():
            state["initial"] = p.estimator(frame, state["centres"])

        def prg():
            if p.prg is not None:
                p.prg.refine(
                    frame, state["centres"], state["initial"], drop_unsure=False,
                    source=state["source"],
                )  # fmt: skip

        steps = {
            "evidence": evidence,
            "mmg": mmg,
            "cluster_triangulate": cluster_triangulate,
            "crg": crg,
            "initial_pose": initial_pose,
            "prg": prg,
            "total": lambda: p(frame),
        }
        return steps, state


def validation_scenes_of(rig, count: int, seed: int):
    """``count`` synthetic scenes of 1-5 people through ``rig`` (the data configs' sampler)."""
    from mvgnn.data.synthetic import capture_space_from_cameras, validation_scenes

    center, size = capture_space_from_cameras(rig.cameras)
    return validation_scenes(rig.cameras, center, size, num_scenes=count, seed=seed,
                             view_names=list(rig.names))  # fmt: skip
