(define (stream blocks1d)
  (:stream sample-pose
    :inputs (?b ?r)
    :domain (and (block ?b) (region ?r))
    :outputs (?p)
    :certified (and (pose ?b ?p) (contained ?b ?p ?r)))
  (:stream test-cfree
    :inputs (?b ?p ?b2 ?p2)
    :domain (and (pose ?b ?p) (pose ?b2 ?p2))
    :certified (cfree ?b ?p ?b2 ?p2)))
