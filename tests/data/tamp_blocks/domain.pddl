; A 1-D world of blocks on a line: pick a block, place it at a sampled pose in a region.
; Placing needs the pose to be clear of every other block where it stands now.
(define (domain blocks1d)
  (:requirements :strips :negative-preconditions :universal-preconditions :equality)
  (:predicates (block ?b) (region ?r) (pose ?b ?p) (contained ?b ?p ?r) (cfree ?b ?p ?b2 ?p2)
               (atpose ?b ?p) (holding ?b) (handempty) (in ?b ?r))
  (:action pick
    :parameters (?b ?p)
    :precondition (and (block ?b) (atpose ?b ?p) (handempty))
    :effect (and (holding ?b) (not (atpose ?b ?p)) (not (handempty))))
  (:action place
    :parameters (?b ?p ?r)
    :precondition (and (holding ?b) (contained ?b ?p ?r)
                       (forall (?b2 ?p2) (imply (atpose ?b2 ?p2) (cfree ?b ?p ?b2 ?p2))))
    :effect (and (atpose ?b ?p) (handempty) (in ?b ?r) (not (holding ?b)))))
