; chembt's chemistry bench: the robot arm moves vessels, pours from one into another on a
; scale, and the devices stir and heat. Every action name is the skill that runs it.
;
; Objects: vessels, devices, reagents, and the values streams produce: poses (?p),
; grasps (?g), arm configurations (?q), trajectories (?t). The continuous facts
; (kin, motion, pourconf, viewconf, cfree, cfreepose, ...) are certified by the streams
; in streams.pddl; the planner never invents them.
;
; Static type facts: (vessel ?v) (movable ?v) (device ?d) (scale ?d) (balance ?d) (stirrer ?d)
; (heater ?d) (reagent ?r) (surface ?s).
; Focus facts, set by the goal being planned, keep the problem small: (active ?v) vessels
; the robot may handle, (blocker ?v) vessels found in the way (they get placements),
; (pourable ?v ?d) pours the goal needs, (observable ?v) vessels the goal looks at, (puton ?v ?d)
; a device whose top the goal may set ?v down on (a solid's beaker on the balance, to weigh it).
; (canmove) stops the planner from chaining two moves: only pick, place, pour and
; observe_turbidity (the actions a move leads to) allow the next one.
; The collision conditions are written (forall (?v2 ?p2) (imply (and (traj ?t) (atpose ..))
; ..)): the type fact on ?t lets Fast Downward's translator ground the axiom it compiles
; this into over trajectories only, not over every object (10x faster on our problems).
(define (domain chemlab)
  (:requirements :strips :negative-preconditions :equality :disjunctive-preconditions
                 :existential-preconditions :universal-preconditions)
  (:predicates
    (vessel ?v) (movable ?v) (active ?v) (blocker ?v) (pourable ?v ?d) (observable ?v) (puton ?v ?d) (device ?d) (scale ?d) (balance ?d) (stirrer ?d) (heater ?d) (reagent ?r) (surface ?s)
    (pose ?v ?p) (supported ?v ?p ?s) (grasp ?v ?g) (conf ?q) (freeconf ?q) (graspconf ?v ?g ?q) (traj ?t)
    (kin ?v ?p ?g ?qpre ?qlift ?t)
    (freemotion ?q1 ?t ?q2) (holdingmotion ?q1 ?t ?q2 ?v ?g)
    (pourconf ?v ?g ?d ?pd ?q) (viewconf ?v ?p ?q)
    (cfree ?t ?v2 ?p2) (cfreepose ?v ?p ?v2 ?p2)
    (atpose ?v ?p) (atconf ?q) (holding ?v ?g) (handempty) (canmove)
    (contains ?v ?r) (tared ?d)
    (added ?r ?v) (stirred ?v) (heated ?v) (observed ?v) (weighed ?v) (waited))

  ; A collision-free motion: free with an empty hand, constrained (upright) while holding.
  (:action move
    :parameters (?q1 ?q2 ?t)
    :precondition (and (atconf ?q1) (canmove)
                       (or (and (handempty) (freemotion ?q1 ?t ?q2))
                           (exists (?v ?g) (and (holding ?v ?g) (holdingmotion ?q1 ?t ?q2 ?v ?g))))
                       (forall (?v2 ?p2) (imply (and (traj ?t) (atpose ?v2 ?p2)) (cfree ?t ?v2 ?p2))))
    :effect (and (atconf ?q2) (not (atconf ?q1)) (not (canmove))))

  ; Approach horizontally from ?qpre, close the gripper, lift to ?qlift.
  (:action pick
    :parameters (?v ?p ?g ?qpre ?qlift ?t)
    :precondition (and (movable ?v) (atpose ?v ?p) (handempty) (atconf ?qpre) (kin ?v ?p ?g ?qpre ?qlift ?t)
                       (forall (?v2 ?p2) (imply (and (traj ?t) (atpose ?v2 ?p2)) (cfree ?t ?v2 ?p2))))
    :effect (and (holding ?v ?g) (atconf ?qlift) (canmove)
                 (not (atpose ?v ?p)) (not (handempty)) (not (atconf ?qpre))))

  ; Lower from ?qlift, open the gripper, retreat to ?qpre; the spot must be clear.
  (:action place
    :parameters (?v ?p ?g ?qpre ?qlift ?t)
    :precondition (and (holding ?v ?g) (atconf ?qlift) (kin ?v ?p ?g ?qpre ?qlift ?t)
                       (forall (?v2 ?p2) (imply (and (traj ?t) (atpose ?v2 ?p2)) (cfree ?t ?v2 ?p2)))
                       (forall (?v2 ?p2) (imply (and (pose ?v ?p) (atpose ?v2 ?p2)) (cfreepose ?v ?p ?v2 ?p2))))
    :effect (and (atpose ?v ?p) (handempty) (atconf ?qpre) (canmove)
                 (not (holding ?v ?g)) (not (atconf ?qlift))))

  ; Zero the scale under the target vessel before the first pour onto it (source in hand). The zero then
  ; holds: a pour weighs by the change of the reading from its start, so a scale read across many pours
  ; (the solubility search's dish) measures what the dish holds against ONE zero, not a sum of zeroings.
  (:action tare
    :parameters (?s ?d ?pd)
    :precondition (and (scale ?s) (atpose ?d ?pd) (supported ?d ?pd ?s) (not (handempty)))
    :effect (tared ?s))

  ; Pour reagent ?r from the held vessel ?v into ?d, weighed by the scale ?s under ?d.
  (:action pour
    :parameters (?v ?g ?q ?r ?d ?pd ?s)
    :precondition (and (holding ?v ?g) (atconf ?q) (pourconf ?v ?g ?d ?pd ?q) (atpose ?d ?pd)
                       (supported ?d ?pd ?s) (scale ?s) (tared ?s) (contains ?v ?r) (reagent ?r) (not (= ?v ?d)))
    :effect (and (contains ?d ?r) (added ?r ?d) (canmove)))

  ; Read the balance ?s under ?v with the hand off it: a solid's stock is weighed before and
  ; after its pour, and the difference is what went into the dish (to the balance's 0.01 g).
  (:action weigh
    :parameters (?s ?v ?p)
    :precondition (and (balance ?s) (atpose ?v ?p) (supported ?v ?p ?s) (handempty))
    :effect (weighed ?v))

  (:action stir
    :parameters (?v ?p ?s)
    :precondition (and (atpose ?v ?p) (supported ?v ?p ?s) (stirrer ?s))
    :effect (stirred ?v))

  (:action heat
    :parameters (?v ?p ?s)
    :precondition (and (atpose ?v ?p) (supported ?v ?p ?s) (heater ?s))
    :effect (heated ?v))

  ; Look at the vessel with the in-hand camera from ?q and measure its turbidity.
  (:action observe_turbidity
    :parameters (?v ?p ?q)
    :precondition (and (atpose ?v ?p) (atconf ?q) (viewconf ?v ?p ?q) (handempty))
    :effect (and (observed ?v) (canmove)))

  (:action wait
    :parameters ()
    :precondition (and)
    :effect (waited)))
