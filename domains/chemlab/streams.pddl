; Streams of the chemlab domain (PDDLStream style). Each is bound by name to a sampler in
; chembt.tamp.chemlab: grasps from the vessel's geometry, placements on the table or a device's top, IK
; (pinocchio), motions (OMPL through chembt.motion, constrained upright while holding),
; pour and view configurations, and collision tests (python-fcl through chembt.collision).
(define (stream chemlab)
  (:stream sample-grasp
    :inputs (?v)
    :domain (and (movable ?v) (active ?v))
    :outputs (?g)
    :certified (grasp ?v ?g))

  (:stream sample-placement
    :inputs (?v ?s)
    :domain (and (movable ?v) (blocker ?v) (surface ?s))
    :outputs (?p)
    :certified (and (pose ?v ?p) (supported ?v ?p ?s)))

  ; A spot on a device's top (the balance) for a vessel the goal puts there: the same
  ; sampler, on the device's top instead of the table.
  (:stream sample-placement-on
    :inputs (?v ?s)
    :domain (and (movable ?v) (puton ?v ?s))
    :outputs (?p)
    :certified (and (pose ?v ?p) (supported ?v ?p ?s)))

  ; IK for a side grasp ?g of ?v standing at ?p: the pre-grasp and lifted configurations
  ; and the approach-close-lift trajectory between them.
  (:stream inverse-kinematics
    :inputs (?v ?p ?g)
    :domain (and (pose ?v ?p) (grasp ?v ?g))
    :outputs (?qpre ?qlift ?t)
    :certified (and (kin ?v ?p ?g ?qpre ?qlift ?t) (conf ?qpre) (conf ?qlift) (freeconf ?qpre)
                    (graspconf ?v ?g ?qlift) (traj ?t)))

  ; Holding ?v with ?g upright, its lip above ?d standing at ?pd.
  (:stream sample-pour
    :inputs (?v ?g ?d ?pd)
    :domain (and (pourable ?v ?d) (grasp ?v ?g) (pose ?d ?pd))
    :outputs (?q)
    :certified (and (pourconf ?v ?g ?d ?pd ?q) (conf ?q) (graspconf ?v ?g ?q)))

  ; The in-hand camera looking down at ?v standing at ?p.
  (:stream sample-view
    :inputs (?v ?p)
    :domain (and (observable ?v) (pose ?v ?p))
    :outputs (?q)
    :certified (and (viewconf ?v ?p ?q) (conf ?q) (freeconf ?q)))

  ; A motion between two configurations (the sampler offers a motion already planned
  ; the other way round, run backwards, before planning a new one).
  (:stream plan-free-motion
    :inputs (?q1 ?q2)
    :domain (and (freeconf ?q1) (freeconf ?q2))
    :outputs (?t)
    :certified (and (freemotion ?q1 ?t ?q2) (traj ?t)))

  (:stream plan-holding-motion
    :inputs (?q1 ?q2 ?v ?g)
    :domain (and (graspconf ?v ?g ?q1) (graspconf ?v ?g ?q2))
    :outputs (?t)
    :certified (and (holdingmotion ?q1 ?t ?q2 ?v ?g) (traj ?t)))

  ; The arm (and what it holds) along ?t stays clear of ?v2 standing at ?p2.
  (:stream test-cfree-traj
    :inputs (?t ?v2 ?p2)
    :domain (and (traj ?t) (pose ?v2 ?p2))
    :certified (cfree ?t ?v2 ?p2))

  ; ?v standing at ?p does not overlap ?v2 standing at ?p2.
  (:stream test-cfree-pose
    :inputs (?v ?p ?v2 ?p2)
    :domain (and (pose ?v ?p) (pose ?v2 ?p2))
    :certified (cfreepose ?v ?p ?v2 ?p2)))
