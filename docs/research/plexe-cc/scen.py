# shared scenario definition: events applied after the step that ends at time t (i.e. before step starting at t)
L=4.0; MG=1.5; X0=500.0; V0=20.0
SCEN={
 "base": dict(ccds={"v0":25,"v1":40,"v2":40,"v3":40},
              events=[(10.0,"v0","ccds",15),(25.0,"v0","ccfa","1:-3"),(28.0,"v0","ccfa","0:0"),(28.0,"v0","ccds",28)]),
 "caps": dict(ccds={"v0":25,"v1":None,"v2":None,"v3":None},   # None = leave default (14)
              events=[(5.0,"v0","ccfa","1:5"),(8.0,"v0","ccfa","1:-12"),(10.0,"v0","ccfa","0:0"),
                      (20.0,"v1","ccds",40),(20.0,"v2","ccds",40),(20.0,"v3","ccds",40),
                      (30.0,"v0","ccumax","0.8"),(30.0,"v0","ccds",35),(40.0,"v0","ccumin","-0.5"),(40.0,"v0","ccds",10)]),
}
