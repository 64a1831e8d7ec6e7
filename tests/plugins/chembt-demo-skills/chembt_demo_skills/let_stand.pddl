; The let_stand action (chembt_demo_skills.stand.LetStand): a vessel standing on a surface,
; with the hand free, is mixed by letting it stand. Written against chembt's chemlab domain
; (domains/chemlab/domain.pddl): its predicates are used as they are, (stood ?v) is new.
(:predicates (stood ?v))

(:action let_stand
  :parameters (?v ?p ?s)
  :precondition (and (vessel ?v) (atpose ?v ?p) (supported ?v ?p ?s) (surface ?s) (handempty))
  :effect (and (stirred ?v) (stood ?v)))
