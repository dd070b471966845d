"""The paper's method end to end: planes -> labelled faces -> vertices -> Kabsch -> base_from_camera."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..cameras import CameraModel, NoiseCheck, cloud_noise_check
from ..detect import DetectedPlane, FaceLabelling, PlaneDetectionOptions
from ..errors import CalibrationError, InputError
from ..geometry import apply_transform, rigid_transform_kabsch
from ..target import Target, check_vertex_ids, load_target
from ._correspondence import ASSIGN_TOL_M, VertexAssignment, assign_vertices, check_touched_geometry
from ._locate import DEFAULT_ESTIMATOR, FacePlane, LocatedVertices, locate_vertices
from ._scale import ScaleCheck, checked_scale
from ._uncertainty import CapturePrior, Uncertainty, estimate_uncertainty

__all__ = ["Calibration", "Exclusion", "PriorDecision", "SolveOptions", "VerdictThresholds", "calibrate", "calibrate_located", "capture_prior_for", "check_touched",
           "next_bad_touch", "stated_trueness", "noise_ratio_limit"]


@dataclass(frozen=True)
class SolveOptions:
    """Options of the correspondence, the fit and its checks (SI units).

    Attributes
    ----------
    vertex_ids : tuple of int or None
        The vertex number (1-based) of each touched row; None: the rows are vertices 1..V in touch order.
    strict_order : bool
        Refuse, rather than reorder, when the geometry says a row is another vertex than declared.
    min_vertices : int
        Fewest vertices the fit may use (the paper recommends at least 9).
    max_excluded : int
        Most touches excluded as bad.
    outlier_floor_m : float, metres
        Floor of the bad-touch threshold.
    outlier_k : float, dimensionless
        A touch is bad when its leave-one-out residual exceeds ``max(outlier_floor_m, outlier_k * sigma)``,
        sigma (metres, per axis) estimated robustly from all leave-one-out residuals.
    working_distance_m : float or None, metres
        Distance along the camera's optical axis (camera optical frame z, forward) where the predicted
        error is given; None: the vertices' mean depth.
    capture_prior : CapturePrior or None
        The camera's per-capture errors that the residuals cannot show (its datasheet trueness); None: the
        ``camera_model``'s at the vertices' depth (zero without a camera model).
    camera_model : CameraModel or None
        The camera's datasheet (``calib.camera_model(name)``): the prior's default, and the point noise the cloud's
        faces are checked against. A cloud noisier than its datasheet widens the prior by the ratio.
    estimator : {"intersect", "model"}
        How :func:`calibrate` finds the vertices in the cloud (:func:`locate_vertices`).
    robot_accuracy_sigma_m : float, metres
        The arm's absolute accuracy at the touches, per axis: an error common to every touch, which no residual shows
        (0: an exact arm, stated as an assumption in the report). ``calib.arm_accuracy_m`` gives the class values.
    stacked_fit : {"auto", "kabsch", "gls"}
        Several captures only (:func:`calib.calibrate_mounted`): ``"auto"`` (the default) is ``"gls"`` for a fused
        camera model and ``"kabsch"`` otherwise (:func:`calib.resolved_stacked_fit`); ``"kabsch"`` fits the stacked pairs as exact up to
        point noise; ``"gls"`` also estimates each capture's own camera error under the per-capture prior
        (:func:`calib.fit_with_capture_errors`), the prior widened as the uncertainty's is: by the cloud's noise, and to
        the captures' own estimates' spread when that is larger (so without a camera model the spread alone sets it).
    robot_accuracy_source : str
        Where ``robot_accuracy_sigma_m`` came from, for the report's assumptions (an option, a class value).
    fit_scale : bool
        Correct each cloud's scale by the one measured against the target's known size (:func:`calib.checked_scale`)
        before the fit; the report says so. Without it the scale is measured, widens the bound when it is, and a scale
        beyond the camera model's stated trueness makes the verdict ``poor``.
    """

    vertex_ids: tuple[int, ...] | None = None
    strict_order: bool = False
    min_vertices: int = 9
    max_excluded: int = 2
    outlier_floor_m: float = 0.5e-3
    outlier_k: float = 5.0
    working_distance_m: float | None = None
    capture_prior: CapturePrior | None = None
    camera_model: CameraModel | None = None
    estimator: str = DEFAULT_ESTIMATOR
    robot_accuracy_sigma_m: float = 0.0
    stacked_fit: str = "auto"  # calib.DEFAULT_STACKED_FIT (defined in calib.arm, which builds on this room)
    robot_accuracy_source: str = "--robot-accuracy-mm"
    fit_scale: bool = False


@dataclass(frozen=True)
class VerdictThresholds:
    """Residual limits of the verdict (metres): ``ok`` within the ok limits, ``poor`` within the poor ones, else ``fail``.

    Attributes
    ----------
    ok_rms_m : float, metres
        Largest RMS of the residual norms for ``ok``.
    ok_max_m : float, metres
        Largest residual norm for ``ok``.
    poor_rms_m : float, metres
        Largest RMS of the residual norms for ``poor`` (above it: ``fail``).
    poor_max_m : float, metres
        Largest residual norm for ``poor`` (above it: ``fail``).
    """

    ok_rms_m: float = 0.5e-3
    ok_max_m: float = 1.0e-3
    poor_rms_m: float = 2.0e-3
    poor_max_m: float = 4.0e-3


@dataclass(frozen=True)
class Exclusion:
    """A touched point left out of the fit: its row (1-based) in the points file, its vertex and why.

    Attributes
    ----------
    row : int
        The row (1-based) of the touched point in the points file.
    vertex : int
        The vertex number (1-based) declared for that row.
    reason : str
        Why it was left out (no vertex near it, or its leave-one-out residual above the threshold).
    loo_residual_m : float, metres
        Its leave-one-out residual norm, robot ``base`` frame (NaN when no vertex explains it).
    """

    row: int
    vertex: int
    reason: str
    loo_residual_m: float = float("nan")


@dataclass(frozen=True, eq=False)
class Calibration:
    """Result of a calibration. Arrays run over the n vertices used by the fit.

    Attributes
    ----------
    base_from_camera : (4, 4) float array, metres
        Maps camera optical-frame points (x right, y down, z forward) to the robot ``base`` frame;
        translation in metres.
    vertex_ids : (n,) int array
        Vertex numbers (1-based) used.
    vertices_camera : (n, 3) float array, metres, camera optical frame
        The vertices found in the cloud.
    touched_base : (n, 3) float array, metres, robot ``base`` frame
        The touched vertices.
    residuals_m : (n, 3) float array, metres, robot ``base`` frame
        ``touched_base - base_from_camera(vertices_camera)``.
    vertex_conditions : (n,) float array, dimensionless
        Condition number of each vertex's 3x3 plane intersection (1 for orthogonal faces).
    vertex_derived : tuple of n tuples of str
        For each vertex, the names of the derived (parallel-shifted) faces among its three planes.
    faces : tuple of FacePlane
        Every face found (measured or derived), camera optical frame.
    planes : tuple of DetectedPlane
        The planes detected in the cloud, camera optical frame.
    labelling : FaceLabelling
        Which face each detected plane is.
    detection_info : dict
        What the plane detection found (``threshold_m``, ``faces_measured``, ``vertices_missing``, ...);
        lengths in metres, as the keys' ``_m`` says.
    timings_s : dict of str to float, seconds
        ``"kabsch"``; with :func:`calibrate` also ``"planes_and_vertices"`` and ``"total"``.
    rows : (n,) int array
        The points file's row (1-based) of each vertex used.
    assignment : VertexAssignment or None
        Which vertex each touched row is, from geometry.
    excluded : tuple of Exclusion
        Touches left out as bad.
    lost : tuple of (int, str)
        ``(vertex, reason)`` of the touched vertices the cloud did not determine.
    loo_residuals_m : (n,) float array, metres
        Leave-one-out residual norm of each vertex used, robot ``base`` frame.
    outlier_threshold_m : float, metres
        The bad-touch limit applied, ``max(outlier_floor_m, outlier_k * sigma)``.
    uncertainty : Uncertainty or None
        The predicted error of the result.
    residual_norms_m : (n,) float array, metres (property)
        Norm of each row of ``residuals_m``.
    rms_m : float, metres (property)
        RMS of the residual norms.
    """

    base_from_camera: np.ndarray
    vertex_ids: np.ndarray
    vertices_camera: np.ndarray
    touched_base: np.ndarray
    residuals_m: np.ndarray
    vertex_conditions: np.ndarray
    vertex_derived: tuple[tuple[str, ...], ...]
    faces: tuple[FacePlane, ...]
    planes: tuple[DetectedPlane, ...]
    labelling: FaceLabelling
    detection_info: dict
    timings_s: dict = field(default_factory=dict)
    rows: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    assignment: VertexAssignment | None = None
    excluded: tuple[Exclusion, ...] = ()
    lost: tuple[tuple[int, str], ...] = ()
    loo_residuals_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    outlier_threshold_m: float = float("nan")
    uncertainty: Uncertainty | None = None

    @property
    def residual_norms_m(self) -> np.ndarray:
        return np.linalg.norm(self.residuals_m, axis=1)

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.mean(np.sum(self.residuals_m**2, axis=1))))


def calibrate(
    touched_base: np.ndarray,
    cloud_camera: np.ndarray,
    *,
    rng: np.random.Generator,
    target: Target | None = None,
    detection: PlaneDetectionOptions = PlaneDetectionOptions(),
    options: SolveOptions = SolveOptions(),
    located: LocatedVertices | None = None,
) -> Calibration:
    """Calibrate the camera to the robot base from touched vertices and one cloud (arrays in metres).

    To calibrate from files with the CLI's unit detection and checks, use :func:`calib.calibrate_files`.

    Parameters
    ----------
    touched_base : (N, 3) float array, metres, robot base frame; row k is vertex ``options.vertex_ids[k]``
        (default: the rows are vertices 1..V in touch order)
    cloud_camera : (M, 3) float array, metres, camera optical frame (x right, y down, z forward)
    rng : numpy Generator (seeds RANSAC; ``cubecal calibrate --seed S`` uses ``numpy.random.default_rng(S)``)
    target : the target's geometry (default: the three-cube target, :func:`calib.load_target`)
    detection : plane detection options
    options : correspondence, bad-touch rejection and uncertainty options
    located : LocatedVertices, optional
        The vertices already located in ``cloud_camera`` (:func:`calib.locate_vertices` with this ``rng``, ``detection``
        and ``options.estimator``), for a caller that calibrates one cloud several times; the cloud is then not searched
        again (and ``rng`` is not drawn from)

    Returns
    -------
    Calibration
        ``base_from_camera``: (4, 4) float array, metres, camera optical frame -> ``base``; ``residuals_m``,
        ``rms_m``, ``uncertainty``, ``excluded``, ``lost`` and the located vertices beside it.

    Raises
    ------
    InputError, PlaneDetectionError, DegenerateGeometryError, CalibrationError
    """
    t0 = time.perf_counter()
    target = load_target() if target is None else target
    touched, declared = check_touched(touched_base, target, options)
    if located is None:
        located = locate_vertices(cloud_camera, target=target, rng=rng, detection=detection, estimator=options.estimator)
    cal = calibrate_located(touched, located, target=target, options=replace(options, vertex_ids=tuple(int(i) for i in declared)))
    t1 = time.perf_counter()
    cal.timings_s.update({"planes_and_vertices": t1 - t0 - cal.timings_s["kabsch"], "total": t1 - t0})
    return cal


def check_touched(touched_base: np.ndarray, target: Target, options: SolveOptions = SolveOptions(), *, what: str = "points file") -> tuple[np.ndarray, np.ndarray]:
    """Shape, count, vertex numbers, and geometry of the touched points. Returns ``(touched (N,3), declared ids (N,))``.

    Parameters
    ----------
    touched_base : (N, 3) float array, metres, robot ``base`` frame
        The touched vertices.
    target : Target
        The target's geometry.
    options : SolveOptions
        ``vertex_ids`` (the vertex of each row, or None for 1..V in touch order) and ``min_vertices``.
    what : str
        How error messages name the points (``"points file"`` by default).

    Returns
    -------
    touched : (N, 3) float array, metres, robot ``base`` frame
        ``touched_base`` as a float array.
    declared : (N,) int array
        The declared vertex number (1-based) of each row.

    Raises
    ------
    InputError
        Wrong shape, NaN or infinite values, a row count the target or the vertex ids do not allow,
        vertex ids out of range or repeated, touched points in the wrong unit or not the target's size.
    DegenerateGeometryError
        The touched points are collinear, or coplanar where the named vertices are not.
    """
    touched = np.asarray(touched_base, float)
    if touched.ndim != 2 or touched.shape[1] != 3:
        raise InputError(f"touched points must have shape (N, 3), got {touched.shape}")
    if not np.all(np.isfinite(touched)):
        raise InputError(f"{what}: touched points contain NaN or infinite values")
    n = len(touched)
    floor = min(options.min_vertices, target.n_vertices)
    if options.vertex_ids is None:
        if n != target.n_vertices:
            # Lead with what is accepted: floor..V touched vertices; fewer than V must say which they are.
            accepted = f"a calibration takes {floor} to {target.n_vertices} touched vertices of the target {target.name!r}"
            if n < floor:
                raise InputError(f"{what} has {n} rows; {accepted} (--min-vertices {options.min_vertices}), named by --vertex-ids or an index column when fewer than {target.n_vertices}")
            if n > target.n_vertices:
                raise InputError(f"{what} has {n} rows; {accepted}, one row each: all of them in touch order needs {target.n_vertices} rows")
            raise InputError(f"{what} has {n} rows; a calibration takes {floor} to {target.n_vertices} vertices, and fewer than {target.n_vertices} "
                             f"must be named by --vertex-ids or an index column\n"
                             f"unnamed rows are vertices 1..{target.n_vertices} of the target {target.name!r} in touch order, which needs {target.n_vertices} rows")
        declared = target.vertex_ids.copy()
    else:
        declared = check_vertex_ids(np.array(options.vertex_ids, int), target, what=f"vertex ids of the {what}")
        if len(declared) != n:
            raise InputError(f"{what} has {n} rows but {len(declared)} vertex ids were given; expected one id per row")
    if n < floor:
        raise InputError(f"{what} has {n} touched vertices; at least {floor} are needed (the paper recommends 9 or more)")
    check_touched_geometry(touched, declared, target, what=what)
    return touched, declared


def _loo_residuals(vertices_camera: np.ndarray, touched: np.ndarray) -> np.ndarray:
    """(n,) norm of each touched point's residual under the fit of all the others (metres)."""
    n = len(touched)
    out = np.empty(n)
    for i in range(n):
        keep = np.arange(n) != i
        fit = rigid_transform_kabsch(vertices_camera[keep], touched[keep])
        out[i] = np.linalg.norm(touched[i] - apply_transform(fit, vertices_camera[i:i + 1])[0])
    return out


#: Median of the chi distribution with 3 degrees of freedom: |e| / sigma for a 3-D isotropic Gaussian.
CHI3_MEDIAN = 1.5381722


def next_bad_touch(loo_m: np.ndarray, vertex_ids: np.ndarray, rows: np.ndarray, *, n_excluded: int, options: SolveOptions,
                   against: str = "the cloud") -> tuple[int | None, float]:
    """The touch to exclude next by its leave-one-out residual, and the limit the residuals were held to.

    The limit is ``max(options.outlier_floor_m, options.outlier_k * sigma)``, with ``sigma`` the residuals' median
    over :data:`CHI3_MEDIAN` (isotropic Gaussian errors in 3-D). :func:`calibrate_located` and
    :func:`calib.calibrate_mounted` call it until it answers None.

    Parameters
    ----------
    loo_m : (n,) float array, metres
        Each touch's leave-one-out residual: its distance from where the fit of the other touches maps its vertex.
    vertex_ids, rows : (n,) int arrays
        Each touch's vertex id and its row in the points file, for the refusal's message.
    n_excluded : int
        Touches excluded so far.
    options : SolveOptions
        ``outlier_floor_m``, ``outlier_k`` and ``max_excluded``.
    against : str
        What the touches are fitted to, for the message (``"the cloud"``, ``"the clouds"``).

    Returns
    -------
    worst : int or None
        Index into ``loo_m`` of the touch to exclude; None when every residual is within the limit.
    threshold_m : float, metres
        The limit.

    Raises
    ------
    CalibrationError
        A residual beyond the limit when ``max_excluded`` touches are out already.
    """
    sigma = float(np.median(loo_m) / CHI3_MEDIAN)
    threshold = max(options.outlier_floor_m, options.outlier_k * sigma)
    worst = int(np.argmax(loo_m))
    if loo_m[worst] <= threshold:
        return None, threshold
    if n_excluded >= options.max_excluded:
        bad = [f"vertex {vertex_ids[k]} (row {rows[k]}, {loo_m[k] * 1e3:.2f} mm)" for k in np.argsort(-loo_m) if loo_m[k] > threshold]
        raise CalibrationError(f"too many touches disagree with {against}: {', '.join(bad)} beyond {threshold * 1e3:.2f} mm after {n_excluded} exclusion(s), "
                               f"more than --max-excluded {options.max_excluded}; check the tool centre point and the touch order")
    return worst, threshold


def calibrate_located(touched_base: np.ndarray, located: LocatedVertices, *, target: Target, options: SolveOptions = SolveOptions()) -> Calibration:
    """Step 4 of the method on vertices already located (``locate_vertices``'s result): correspondence, Kabsch, bad touches.

    1. The vertex each touched row is, from geometry (``assign_vertices``); with ``strict_order`` a row that
       is another vertex than declared is refused.
    2. Vertices the cloud does not determine (faces missing) are left out, each with its reason.
    3. Kabsch, then leave-one-out residuals: a touch whose residual under the fit of the others exceeds
       ``max(outlier_floor_m, outlier_k * sigma)`` is excluded, worst first, at most ``max_excluded`` of them.
    4. The uncertainty of the result from its residuals (``estimate_uncertainty``).

    The same cloud can be calibrated against several sets of touches without locating its vertices again.

    Parameters
    ----------
    touched_base : (N, 3) float array, metres, robot ``base`` frame
        The touched vertices; row k is vertex ``options.vertex_ids[k]`` (default: vertices 1..V in touch order).
    located : LocatedVertices
        :func:`locate_vertices`'s result (``vertices_camera`` in metres, camera optical frame, x right,
        y down, z forward).
    target : Target
        The target's geometry.
    options : SolveOptions
        Correspondence, bad-touch rejection and uncertainty options.

    Returns
    -------
    Calibration
        ``base_from_camera``: (4, 4) float array, metres, camera optical frame -> ``base``; the residuals,
        exclusions, lost vertices and uncertainty beside it. Its ``timings_s`` holds ``"kabsch"`` only.

    Raises
    ------
    InputError
        Bad touched points (see :func:`check_touched`), or with ``strict_order`` touches out of the declared order.
    DegenerateGeometryError
        Collinear or coplanar touched points.
    CalibrationError
        More bad touches than ``max_excluded``, or fewer than ``min_vertices`` vertices left for the fit.
    """
    touched, declared = check_touched(touched_base, target, options)
    t1 = time.perf_counter()
    located = checked_scale(located, target, trueness=stated_trueness(options), fit_scale=options.fit_scale)
    assignment = assign_vertices(touched, declared, target)
    if options.strict_order and assignment.relabelled:
        rows = "; ".join(f"row {r} is vertex {f}, not {d}" for r, d, f in assignment.relabelled)
        raise InputError(f"points file: touched out of order, and --strict-order refuses to reorder; drop --strict-order to take the order from geometry\n"
                         f"{rows}")
    excluded: list[Exclusion] = [Exclusion(r, int(declared[r - 1]), f"no vertex of the target within {ASSIGN_TOL_M * 1e3:.0f} mm of it under the pose that fits the other touches", float("nan"))
                                 for r in assignment.unexplained]
    if len(excluded) > options.max_excluded:
        raise CalibrationError(f"too many touches disagree with the target's geometry: rows {', '.join(str(e.row) for e in excluded)} are within {ASSIGN_TOL_M * 1e3:.0f} mm of no vertex "
                               f"under the pose that fits the others, more than --max-excluded {options.max_excluded}; check the tool centre point and the points file's unit")
    vertices_all = located.vertices_camera
    missing_faces = located.detection_info.get("vertex_missing_faces", {})
    lost: list[tuple[int, str]] = []
    rows = []
    for r, vid in enumerate(assignment.vertex_of_row, start=1):
        if vid == 0:
            continue
        if not np.isfinite(vertices_all[vid - 1, 0]):
            faces = missing_faces.get(int(vid), [])
            lost.append((int(vid), f"face{'s' if len(faces) > 1 else ''} {', '.join(faces)} not found in the cloud (occluded, shadowed or out of view) and not derivable from a parallel face"
                         if faces else "not determined by the cloud"))
            continue
        rows.append(r)
    rows_arr = np.array(rows, int)

    floor = min(options.min_vertices, target.n_vertices)  # a target with fewer vertices than the minimum: all of them

    def refuse_if_too_few(n: int) -> None:
        if n < floor:
            parts = []
            if lost:
                parts.append("lost in the cloud: " + ", ".join(f"{v} ({why})" for v, why in lost))
            if excluded:
                parts.append("excluded touches: " + ", ".join(f"vertex {e.vertex} (row {e.row})" for e in excluded))
            raise CalibrationError(f"only {n} vertices remain for the fit, fewer than the minimum of {floor}" + (": " + "; ".join(parts) if parts else ""))

    refuse_if_too_few(len(rows_arr))
    ids = assignment.vertex_of_row[rows_arr - 1]
    while True:
        v_cam, t_base = vertices_all[ids - 1], touched[rows_arr - 1]
        loo = _loo_residuals(v_cam, t_base)
        worst, threshold = next_bad_touch(loo, ids, rows_arr, n_excluded=len(excluded), options=options)
        if worst is None:
            break
        excluded.append(Exclusion(int(rows_arr[worst]), int(ids[worst]), f"leave-one-out residual {loo[worst] * 1e3:.3f} mm > {threshold * 1e3:.3f} mm (a slipped tip or a wrong corner?)", float(loo[worst])))
        keep = np.arange(len(rows_arr)) != worst
        rows_arr, ids = rows_arr[keep], ids[keep]
        refuse_if_too_few(len(rows_arr))
    base_from_camera = rigid_transform_kabsch(v_cam, t_base)
    residuals = t_base - apply_transform(base_from_camera, v_cam)
    _check_model_against_faces(located, base_from_camera, t_base, ids)
    prior = capture_prior_for([located], options, depth_m=float(np.mean(v_cam[:, 2])))
    uncertainty = estimate_uncertainty(base_from_camera, v_cam, residuals, working_distance_m=options.working_distance_m, prior=prior.prior.with_scale_floor(prior.measured_scale_sigma),
                                       scale_checks=prior.scale_checks, scale_bias=prior.scale_bias, noise_ratio_limit=noise_ratio_limit(options),
                                       cov_fit_twist_camera=located.camera_from_target_covariance, prior_stated=prior.stated, inflation=prior.inflation, inflation_reasons=prior.reasons,
                                       assumptions=prior.assumptions, noise_ratio=prior.noise_ratio, robot_accuracy_sigma_m=options.robot_accuracy_sigma_m)
    t2 = time.perf_counter()
    return Calibration(
        base_from_camera=base_from_camera, vertex_ids=ids.copy(), vertices_camera=v_cam, touched_base=t_base,
        residuals_m=residuals, vertex_conditions=located.conditions[ids - 1], vertex_derived=tuple(located.derived[i - 1] for i in ids),
        faces=tuple(f for f in located.faces if f is not None), planes=located.planes, labelling=located.labelling,
        detection_info=located.detection_info, timings_s={"kabsch": t2 - t1}, rows=rows_arr.copy(), assignment=assignment,
        excluded=tuple(excluded), lost=tuple(lost), loo_residuals_m=loo, outlier_threshold_m=threshold, uncertainty=uncertainty,
    )


@dataclass(frozen=True)
class PriorDecision:
    """The per-capture prior the uncertainty uses, and how it was arrived at.

    Attributes
    ----------
    stated : CapturePrior
        As given (``SolveOptions.capture_prior``) or as the camera model's datasheet states it at the vertices' depth.
    prior : CapturePrior
        ``stated`` widened by ``inflation``.
    inflation : float
        >= 1: the cloud's noise over the datasheet's, when larger (the per-capture errors assumed to grow alike).
    reasons : tuple of str
        Why it was widened.
    assumptions : tuple of str
        What the data cannot show and the bound takes on trust.
    noise_ratio : float
        The captures' median noise ratio (NaN without a camera model).
    noise_checks : tuple of NoiseCheck
        Each capture's face-by-face comparison.
    scale_checks : tuple of ScaleCheck
        Each capture's scale against the target (those that could be measured).
    measured_scale_sigma : float
        The scale's uncertainty once measured, which the bound takes at least (a drift common to every capture, so not
        averaged over them): the measurement's sigma (over the captures, inverse-variance weighted), or with ``fit_scale``
        the corrections' largest sigma; 0 when none is measured.
    scale_bias : float
        The measured scale error left in the result (not corrected), whose shift ``k c`` the bound adds as a known error;
        0 when none is measured (or it was corrected, or the cloud is fused).
    """

    stated: CapturePrior
    prior: CapturePrior
    inflation: float
    reasons: tuple[str, ...]
    assumptions: tuple[str, ...]
    noise_ratio: float
    noise_checks: tuple[NoiseCheck, ...] = ()
    scale_checks: tuple[ScaleCheck, ...] = ()
    measured_scale_sigma: float = 0.0
    scale_bias: float = 0.0


def _check_model_against_faces(located: LocatedVertices, base_from_camera: np.ndarray, touched_base: np.ndarray, vertex_ids: np.ndarray) -> None:
    """Refuse a model-estimator calibration that the faces' own vertices contradict.

    With ``estimator="model"`` every vertex is the posed model's, so the touches' residuals show only the touches'
    errors: they fit a wrongly posed model as well as a rightly posed one. A fit that left the faces' own evidence (the
    robust Gauss-Newton converging elsewhere than its start from the faces' plane intersections) would then pass
    unseen. Those intersections (``vertices_camera_intersected``), mapped by the result, must land on their touches
    within the shape check's limit (2 mm, or twice the detection threshold), as a correct fit's do (0.1-4 mm for the
    Kinect at 1-3 times its noise). A labelling wrong but self-consistent moves both alike and is refused earlier, in
    :func:`locate_vertices` (three measured faces, one per direction).
    """
    intersected = located.vertices_camera_intersected
    if intersected is None:
        return
    v = intersected[vertex_ids - 1]
    ok = np.isfinite(v[:, 0])
    if not ok.any():
        return
    gap = np.linalg.norm(touched_base[ok] - apply_transform(base_from_camera, v[ok]), axis=1)
    limit = max(2e-3, 2.0 * located.detection_info["threshold_m"])
    if np.sqrt(np.mean(gap**2)) > limit:
        worst = vertex_ids[ok][int(gap.argmax())]
        raise CalibrationError(f"the faces found disagree with the touches: their plane intersections land {np.sqrt(np.mean(gap**2)) * 1e3:.1f} mm RMS from the touched "
                               f"points (vertex {worst}: {gap.max() * 1e3:.1f} mm; limit {limit * 1e3:.1f} mm), so the faces are likely mislabelled; "
                               "try --estimator intersect or another --seed")


def capture_prior_for(located: list[LocatedVertices], options: SolveOptions, *, depth_m: float) -> PriorDecision:
    """The prior for captures ``located`` (``locate_vertices`` results) at the vertices' depth ``depth_m`` (metres).

    The stated prior is ``options.capture_prior``, else the camera model's at ``depth_m``, else zero. With a camera
    model, each measured face's fit RMS is compared with the datasheet's point noise there (:func:`calib.cloud_noise_check`);
    when the median ratio over the captures exceeds 1, the prior is widened by it, and the report says so.

    Parameters
    ----------
    located : list of LocatedVertices
        The captures' :func:`calib.locate_vertices` results (``faces``, ``face_points``: camera optical frame, metres).
    options : SolveOptions
        ``capture_prior`` and ``camera_model``.
    depth_m : float, metres
        The vertices' depth, where the camera model's depth offset is evaluated.

    Returns
    -------
    PriorDecision
    """
    model = options.camera_model
    stated = options.capture_prior if options.capture_prior is not None else (model.capture_prior(depth_m) if model is not None else CapturePrior())
    checks = tuple(c for c in (cloud_noise_check(loc.faces, loc.face_points, model) for loc in located) if c is not None) if model is not None else ()
    ratio = float(np.median([c.ratio for c in checks])) if checks else float("nan")
    inflation, reasons = 1.0, []
    if np.isfinite(ratio) and ratio > 1.0:
        inflation = ratio
        reasons.append(f"the faces' fit residuals are {ratio:.2f} x the {model.name} datasheet's point noise: the camera is noisier than stated, "
                       f"and its per-capture errors are taken to be {ratio:.2f} x the stated ones")
    assumptions = []
    if stated.is_zero:
        assumptions.append("no camera prior was given (--camera-model or --camera-*-sigma): the camera's per-capture errors (its frame's rotation, "
                           "shift and scale), which no residual of one capture shows, are taken as zero")
    else:
        source = "as stated by --camera-*-sigma" if options.capture_prior is not None else f"as the {model.name} datasheet states them"
        assumptions.append(f"the camera's per-capture errors (its frame's rotation, shift and scale), which one capture's residuals cannot show, are {source}"
                           + (", widened with the cloud's noise (assumed to grow in proportion to it)" if inflation > 1.0 else ""))
    if model is None:
        assumptions.append("the cloud's noise was not compared with a datasheet (give --camera-model)")
    if options.robot_accuracy_sigma_m > 0:
        assumptions.append(f"the arm's absolute accuracy at the touches is {options.robot_accuracy_sigma_m * 1e3:.3g} mm per axis ({options.robot_accuracy_source}), "
                           "an error common to every touch that no residual shows; a TCP offset is not in the bound")
    else:
        assumptions.append("the touches' errors are independent between vertices: an error common to every touch (a TCP offset, the arm's absolute "
                           "accuracy at the target) moves the result without a trace in the residuals and is not in the bound: the arm is taken as exact "
                           "(state its accuracy with --robot-accuracy-mm or --arm-kinematics)")
    # What the prior explains of an apparent scale: its scale sigma, which holds the datasheet's depth offset (CameraModel.capture_prior).
    expected = float(stated.scale_sigma * inflation)
    scales = tuple(replace(loc.scale_check, expected=expected) for loc in located if loc.scale_check is not None)
    measured, bias = 0.0, 0.0
    corrected = [c for c in scales if c.corrected]
    fused = model is not None and model.fusion
    if fused and scales and not corrected:
        # A fused scan's surfaces sit a fraction of a TSDF voxel off the true ones: the target looks larger or smaller about its own
        # centre, which its shape cannot tell from a scale about the camera's origin (the Kinect's vertices show some 1000-3000 ppm).
        assumptions.append(f"the cloud is fused ({model.name}): its surfaces' offset mimics a scale, so the scale measured against the target "
                           f"({', '.join(f'{c.scale_error * 1e6:+.0f} ppm' for c in scales)}) is reported, not used; the datasheet states no trueness")
        scales = tuple(replace(c, trueness=None) for c in scales)
    elif corrected:
        measured = max(c.sigma for c in corrected)
        reasons.append(f"the cloud's scale was corrected by the one measured against the target ({', '.join(f'{c.scale_error * 1e6:+.0f} ppm' for c in corrected)}, "
                       f"--fit-scale): the result's scale error is taken as that measurement's, +-{measured * 1e6:.0f} ppm")
    elif any(c.significant for c in scales):
        # The scale is measured: its error moves the result by k c (c the vertices' centroid, camera frame), known up to the
        # measurement's sigma. The bound takes that shift as a known bias and the measurement's sigma as the scale's uncertainty.
        weights = np.array([1.0 / c.sigma**2 for c in scales])
        bias = float(np.sum(weights * np.array([c.scale_error for c in scales])) / np.sum(weights))
        measured = float(np.sqrt(1.0 / np.sum(weights)))
        reasons.append(f"the cloud's scale, measured against the target's known size, is {bias * 1e6:+.0f} ppm (+-{measured * 1e6:.0f}), more than the camera's "
                       f"prior explains ({expected * 1e6:.0f} ppm): the bound adds the shift it makes as a known error, with its sigma "
                       "(--fit-scale corrects it instead)")
    if not scales:
        assumptions.append("the cloud's scale could not be measured against the target (fewer than 5 vertices on measured faces): it is taken as the prior states")
    return PriorDecision(stated, stated.scaled(inflation), inflation, tuple(reasons), tuple(assumptions), ratio, checks, scales, measured, bias)


def noise_ratio_limit(options: SolveOptions) -> float:
    """The camera model's ``noise_ratio_limit`` (infinite without a camera model or a stated one)."""
    limit = None if options.camera_model is None else options.camera_model.noise_ratio_limit
    return float("inf") if limit is None else float(limit)


def stated_trueness(options: SolveOptions) -> float | None:
    """The camera model's stated scale trueness (relative), None without a camera model or a stated one."""
    return None if options.camera_model is None else options.camera_model.scale_trueness


