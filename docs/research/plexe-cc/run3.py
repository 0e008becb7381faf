import libsumo as t, json, sys
name=sys.argv[1]; N=int(sys.argv[2])
P="carFollowModel."
def sp(v,k,val): t.vehicle.setParameter(v,P+k,str(val))
def gp(v,k): return t.vehicle.getParameter(v,P+k)
t.start(["sumo","-c","sim.sumocfg","--collision.action","none"])
L=4.0; MG=1.5; X0=800.0; V0=20.0
ids=["v0","v1","v2","v3"]
if name=="beacons":
    gaps=[5.0,5.0,2+0.5*V0]
else:
    gaps=[15+0.8*V0 - MG]*3   # consensus: bumper gap 15+h*v0 ; radar gap subtracts minGap
pos={"v0":X0}
for i in range(1,4): pos[ids[i]]=pos[ids[i-1]]-L-MG-gaps[i-1]
for v in ids: t.vehicle.add(v,"r",departPos=str(pos[v]),departSpeed=str(V0),typeID="cc")
t.simulationStep()
for v in ids: sp(v,"ccds",40)
sp("v0","ccds",25); sp("v0","ccac",1)
if name=="beacons":
    sp("v1","ccac",2); sp("v2","ccac",2); sp("v2","ccup",1); sp("v2","ccca",0); sp("v3","ccac",4)
    front={"v1":"v0","v2":"v1","v3":"v2"}
else:
    for i in range(1,4): sp(ids[i],"ccvp",i); sp(ids[i],"ccps",4); sp(ids[i],"ccac",5)
events=[(10.0,"v0","ccds",15),(25.0,"v0","ccfa","1:-3"),(28.0,"v0","ccfa","0:0"),(28.0,"v0","ccds",28)]
def beacon():
    sa={v:gp(v,"ccsa") for v in ids}
    if name=="beacons":
        for f,fr in front.items():
            s,a,u,x,y,tm,vx,vy,ang=sa[fr].split(":")
            sp(f,"ccpsa",":".join([s,a,x,y,tm,u,vx,vy,ang]))
            s,a,u,x,y,tm,vx,vy,ang=sa["v0"].split(":")
            sp(f,"cclsa",":".join([s,a,x,y,tm,u,vx,vy,ang]))
    else:
        for i,f in enumerate(ids):
            if i==0: continue
            for j,o in enumerate(ids):
                if j==i: continue
                s,a,u,x,y,tm,vx,vy,ang=sa[o].split(":")
                sp(f,"ccvd",":".join([str(j),s,a,x,y,tm,"4",u,vx,vy,ang]))
    return sa
def snap(sa):
    r={"t":t.simulation.getTime(),"ccsa":sa}
    for v in ids:
        r[v]=dict(x=t.vehicle.getLanePosition(v),v=t.vehicle.getSpeed(v),a=t.vehicle.getAcceleration(v),sf=t.vehicle.getSpeedFactor(v),
                  px=t.vehicle.getPosition(v)[0],py=t.vehicle.getPosition(v)[1])
    return r
log=[snap(beacon())]
for k in range(N):
    tt=t.simulation.getTime()
    for (te,v,key,val) in events:
        if abs(tt-te)<1e-9: sp(v,key,val)
    t.simulationStep(); log.append(snap(beacon()))
t.close()
json.dump(log,open(f"log3_{name}.json","w"))
print(name,{v:(round(log[-1][v]["x"],3),round(log[-1][v]["v"],4)) for v in ids}, "ccsa v0 last", log[-1]["ccsa"]["v0"])
